//! Control: `steer.ObservedControl` on a Python model (callable or traced), and the Rust
//! cart-pole timed in the calling process for the peer benchmark.

pub(crate) mod cartpole;
pub(crate) mod observed;
pub(crate) mod solve;
