//! Stereo calibration files (ROS camera_info pairs, OpenCV stereo files).
