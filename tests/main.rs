//! End-to-end tests of the `conav` binary, the Zenoh edge, the web server and the site, one
//! binary (linked once).

mod support;

mod cli;
mod hardware;
mod layering;
mod python_client;
mod recording;
mod ros2;
mod sensor_models;
mod site;
mod study;
mod ui_limits;
mod ui_server;
mod versions;
mod zenoh_e2e;
mod zenoh_security;
