//! The names DDS sees for ROS 2 messages and topics.

use serde::Serialize;
use serde::de::DeserializeOwned;

/// A ROS 2 message type: its package and name, from which its ROS and DDS type names follow.
///
/// # Example
/// ```
/// use steer_ros2::RosMessage;
/// use steer_ros2::messages::std_msgs::Float64;
/// assert_eq!(Float64::ros_type_name(), "std_msgs/msg/Float64");
/// assert_eq!(Float64::dds_type_name(), "std_msgs::msg::dds_::Float64_");
/// ```
pub trait RosMessage: Serialize + DeserializeOwned + 'static {
    /// The ROS package, e.g. `geometry_msgs`.
    const PACKAGE: &'static str;
    /// The message's name in its package, e.g. `PoseStamped`.
    const NAME: &'static str;

    /// `package/msg/Name`, as ROS tools write it.
    fn ros_type_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }

    /// `package::msg::dds_::Name_`, the type name ROS 2's DDS middlewares register.
    fn dds_type_name() -> String {
        format!("{}::msg::dds_::{}_", Self::PACKAGE, Self::NAME)
    }
}

/// Why a topic name is not a valid absolute ROS 2 name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("topic name `{name}`: {why}")]
pub struct NameError {
    /// The name as given.
    pub name: String,
    /// What is wrong with it.
    pub why: &'static str,
}

/// The DDS topic of an absolute ROS 2 topic name: `/tracker/tip` is `rt/tracker/tip`.
///
/// Names must be absolute (a relative name would depend on a node's namespace), made of
/// tokens of letters, digits and `_` that do not start with a digit, separated by single `/`,
/// with no trailing `/`.
///
/// # Errors
/// [`NameError`] with the reason.
///
/// # Example
/// ```
/// use steer_ros2::dds_topic_name;
/// assert_eq!(dds_topic_name("/emns/field_command")?, "rt/emns/field_command");
/// assert!(dds_topic_name("tracker/tip").is_err()); // relative
/// assert!(dds_topic_name("/tracker//tip").is_err());
/// # Ok::<(), steer_ros2::NameError>(())
/// ```
pub fn dds_topic_name(name: &str) -> Result<String, NameError> {
    let fail = |why| {
        Err(NameError {
            name: name.to_string(),
            why,
        })
    };
    let Some(rest) = name.strip_prefix('/') else {
        return fail("must be absolute (start with `/`)");
    };
    if rest.is_empty() {
        return fail("names no topic");
    }
    for token in rest.split('/') {
        let mut chars = token.chars();
        match chars.next() {
            None => return fail("has an empty token (`//` or a trailing `/`)"),
            Some(c) if c.is_ascii_digit() => return fail("has a token that starts with a digit"),
            Some(_) => {}
        }
        if !token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return fail("may hold only letters, digits, `_` and `/`");
        }
    }
    Ok(format!("rt{name}"))
}

#[cfg(test)]
mod tests {
    use super::dds_topic_name;

    #[test]
    fn absolute_names_map_to_rt_topics_and_others_are_refused() {
        assert_eq!(dds_topic_name("/tf").as_deref(), Ok("rt/tf"));
        assert_eq!(
            dds_topic_name("/steer/tip_estimate").as_deref(),
            Ok("rt/steer/tip_estimate")
        );
        for bad in ["", "/", "tip", "/a/", "/a//b", "/1a", "/a-b", "/a b", "/é"] {
            assert!(dds_topic_name(bad).is_err(), "{bad:?} was accepted");
        }
    }
}
