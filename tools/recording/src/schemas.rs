//! Message definitions stored in MCAP schema records (`ros2msg` encoding), so Foxglove and ROS 2
//! tools decode the CDR messages without any other file.

const SEP: &str =
    "================================================================================\n";

const HEADER: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
const TIME: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";

pub const IMAGE_NAME: &str = "sensor_msgs/msg/Image";
pub const CAMERA_INFO_NAME: &str = "sensor_msgs/msg/CameraInfo";
pub const POINT_CLOUD2_NAME: &str = "sensor_msgs/msg/PointCloud2";

pub fn image() -> String {
    format!(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n{SEP}{HEADER}{SEP}{TIME}"
    )
}

pub fn camera_info() -> String {
    format!(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n{SEP}{HEADER}{SEP}{TIME}{SEP}MSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n"
    )
}

pub fn point_cloud2() -> String {
    format!(
        "std_msgs/Header header\nuint32 height\nuint32 width\nsensor_msgs/PointField[] fields\nbool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n{SEP}{HEADER}{SEP}{TIME}{SEP}MSG: sensor_msgs/PointField\nuint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\nuint8 INT32=5\nuint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\nstring name\nuint32 offset\nuint8 datatype\nuint32 count\n"
    )
}

/// A permissive JSON schema for regrasp's own JSON channels (headers, grasps, plans, commands).
pub fn json_object(title: &str) -> String {
    format!(r#"{{"title":"{title}","type":"object"}}"#)
}
