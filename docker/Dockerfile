# labtwin on a system ROS 2 Jazzy (the official image): the same packages, built by colcon.
#   docker build -f docker/Dockerfile -t labtwin .
#   docker run --rm labtwin                      # runs scenarios/ideal_short.yaml
# Not buildable on the development machines (no Docker engine there): keep it in step with
# src/*/package.xml and requirements.txt by hand.
FROM ros:jazzy

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-numpy python3-scipy python3-yaml python3-matplotlib \
        python3-colcon-common-extensions python3-lz4 python3-zstandard \
    && rm -rf /var/lib/apt/lists/*
# Not in rosdep / Debian at these versions: the bag libraries and allantools.
RUN pip3 install --break-system-packages --no-deps \
        rosbags==0.11.9 ruamel.yaml==0.19.1 mcap==1.6.0 mcap-ros2-support==0.6.0 \
        allantools==2024.6 rich==15.0.0 markdown-it-py==4.3.0 mdurl==0.1.2 Pygments==2.21.0
# labtwin study montecarlo: dask.distributed with its own dependencies (pure Python wheels)
RUN pip3 install --break-system-packages dask==2026.11.0 distributed==2026.11.0
# acutrol_driver: ACL through pyvisa's pure-Python backend
RUN pip3 install --break-system-packages pyvisa==1.16.2 pyvisa-py==0.8.1

WORKDIR /labtwin
COPY src ros2_ws/src
COPY scenarios scenarios
RUN . /opt/ros/jazzy/setup.sh && cd ros2_ws && colcon build --event-handlers console_direct-

ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
CMD ["bash", "-c", ". /opt/ros/jazzy/setup.sh && . ros2_ws/install/setup.sh && labtwin run scenarios/ideal_short.yaml --out /tmp/run && cat /tmp/run/results.yaml"]
