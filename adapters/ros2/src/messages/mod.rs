//! The ROS 2 message types steer exchanges, one module per ROS package. Each struct has the
//! fields of its ROS definition in their order (CDR is positional), with REP 103 units.
//!
//! # Example
//! ```
//! use steer_ros2::messages::geometry_msgs::Vector3Stamped;
//! use steer_ros2::RosMessage;
//! let mut field = Vector3Stamped::default();
//! field.vector.z = 5e-3; // tesla
//! assert_eq!(Vector3Stamped::ros_type_name(), "geometry_msgs/msg/Vector3Stamped");
//! ```

pub mod builtin_interfaces;
pub mod geometry_msgs;
pub mod nav_msgs;
pub mod sensor_msgs;
pub mod std_msgs;
pub mod tf2_msgs;

/// Implements [`crate::RosMessage`] for each `Type` of a package.
macro_rules! ros_messages {
    ($package:literal: $($name:ident),+ $(,)?) => {
        $(
            impl crate::RosMessage for $name {
                const PACKAGE: &'static str = $package;
                const NAME: &'static str = stringify!($name);
            }
        )+
    };
}
pub(crate) use ros_messages;
