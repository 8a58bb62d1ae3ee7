cmake_minimum_required(VERSION 3.8)
project(lab_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SampleBatch.msg"
  "msg/FlowCredit.msg"
  "msg/ImuErrors.msg"
  "msg/SensorErrors.msg"
  "msg/CalibrationProgress.msg"
  "msg/CalibrationResult.msg"
  "msg/RecorderStatus.msg"
  "srv/MoveAxes.srv"
  "srv/SpinAxis.srv"
  "srv/StopAxes.srv"
  "srv/GetAxesStatus.srv"
  "action/RunCalibration.action"
  DEPENDENCIES action_msgs builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
