//! The catheter: `steer.CatheterModel` (its disturbance seen through the tip) and the
//! `catheter` studies (shape, track).

pub(crate) mod model;
pub(crate) mod studies;
