//! The Velodyne VLP-16's geometry and timing, from its user manual (rev. E): what the
//! simulated sensor models and the driver decodes, in one place.

/// Lasers per firing sequence.
pub const LASERS: usize = 16;
/// Each laser's vertical angle (degrees), by laser index (the order it fires in).
pub const VERTICAL_DEG: [f64; LASERS] = [
    -15.0, 1.0, -13.0, 3.0, -11.0, 5.0, -9.0, 7.0, -7.0, 9.0, -5.0, 11.0, -3.0, 13.0, -1.0, 15.0,
];
/// Each laser's vertical offset from the sensor's origin (mm), by laser index: a return at
/// distance d of laser l is at z = d·sin ω + o·cos ω, xy = d·cos ω − o·sin ω.
pub const VERTICAL_OFFSET_MM: [f64; LASERS] = [
    11.2, -0.7, 9.7, -2.2, 8.1, -3.7, 6.6, -5.1, 5.1, -6.6, 3.7, -8.1, 2.2, -9.7, 0.7, -11.2,
];
/// The time between two lasers' firings (s).
pub const FIRING_S: f64 = 2.304e-6;
/// The time between two firing sequences (s): 16 firings and a recharge.
pub const SEQUENCE_S: f64 = 55.296e-6;
/// A distance unit on the wire (m).
pub const DISTANCE_UNIT_M: f64 = 0.002;

/// The ring of a laser, as the ROS velodyne driver numbers them: its rank from the lowest
/// beam (0, −15°) up (15, +15°).
pub fn ring_of(laser: usize) -> u8 {
    (if laser.is_multiple_of(2) {
        laser / 2
    } else {
        8 + laser / 2
    }) as u8
}
