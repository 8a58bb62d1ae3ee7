# Estimated errors, same convention as ImuErrors, with 1-sigma from the residuals.
std_msgs/Header header
bool success
string reason
SensorErrors gyro
SensorErrors accel
SensorErrors gyro_sigma
SensorErrors accel_sigma
# Gyro g-sensitivity (rad/s per m/s^2, row-major 3x3: gyro axis i per specific force axis j)
# and its 1-sigma, when estimated (calibration_node estimate_g_sensitivity); else empty.
float64[] gyro_g_sensitivity
float64[] gyro_g_sensitivity_sigma
# The table's non-orthogonality (rad: outer-middle, middle-inner, inner-outer) and its
# 1-sigma, when estimated with the IMU errors (calibration_node estimate_table_axes); else empty.
float64[] table_non_orthogonality
float64[] table_non_orthogonality_sigma
