//! The simulator's closed-loop tests, one binary (linked once): each module drives the
//! robot node in a scenario through the simulated sensors and checks what a rider relies on.

mod support;

mod blending;
mod building;
mod built_map;
mod camera;
mod contacts;
mod doorways;
mod lidar_odometry;
mod localisation;
mod loop_closure;
mod manual;
mod navigation;
mod people;
mod replay;
mod rider_link;
mod safety;
