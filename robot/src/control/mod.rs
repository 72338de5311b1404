//! Control: the shared MPC, the blend weight η, the reference it tracks, the wheel PID and
//! the R-Net drive mapping.

pub mod blend;
pub mod mpc;
pub mod pid;
pub mod reference;
pub mod rnet;
