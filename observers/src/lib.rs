//! # steer-observers
//!
//! State and parameter estimation for any plant written against `steer_framework`: the EKF with
//! asynchronous multi-rate sensors, the extended RTS smoother, iterated smoothers and EM
//! identification. These arrive with the estimation work (see `docs/architecture.md`); this
//! release holds the crate's place in the workspace and its dependency rule (it depends on
//! `steer-framework` only).
