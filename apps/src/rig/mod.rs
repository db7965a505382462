//! Running the needle and the catheter on a rig over OpenIGTLink or ROS 2: the TOML rig file, the rig
//! simulator that `rig-sim` serves, and `needle track --rig` / `catheter track --rig`, which
//! drive any such rig with the code that would drive hardware (docs/decisions/0014-openigtlink.md).

mod catheter;
mod file;
mod needle;
mod outcome;
mod ros2_file;
mod ros2_sim;
mod ros2_track;
mod server;
mod sim;

pub use catheter::{CatheterRigReport, catheter_rig_config, run_catheter_track_rig};
pub use file::{
    DEFAULT_LENGTH_LIMITS_M, MAX_CAMERA_PX, MAX_SPEED_UP, MAX_TRACKER_RATE_HZ, NIS_GATE_3,
    RigCamera, RigCameras, RigEmns, RigField, RigFile, RigLink, RigPlant, RigSafety, RigSimulation,
    RigTracker,
};
pub use needle::{RigTrackReport, needle_rig_scenario, run_track_rig};
pub use outcome::{RigFailure, RigLinkReport};
pub use ros2_file::{RigRos2, RigRos2Frames, RigRos2Qos, RigRos2Topics};
pub use sim::{RigAddresses, RigFaults, RigSimReport, RigStart, serve_rig, spawn_rig};

/// The device name under which `rig-sim` also publishes the true tip (simulation only: a real
/// rig has no such device; `track --rig` uses it for the error when present).
pub const TRUE_TIP_DEVICE: &str = "TrueTip";
