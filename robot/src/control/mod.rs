//! Control: the shared MPC, the blend weight η, and the references it tracks.

pub mod blend;
pub mod mpc;
pub mod reference;
