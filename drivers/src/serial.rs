//! Serial devices (the IMU, the motor board): a port opened with errors that say what to do,
//! and a thread per device that reads it, hands the bytes to the device's protocol, writes
//! what the protocol asks, and reopens the port when it goes. What must not wait for the
//! thread's next read (a drive command) is written at once from the caller's thread
//! ([`SerialDevice::write_now`]); one lock orders every write.

use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use serialport::SerialPort;

use crate::ChairClock;

/// Why a serial port cannot be used, in words that say what to do.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SerialError {
    #[error("no device at {path}: is it plugged in? (`ls -l /dev/serial/by-id/` lists the serial devices by name)")]
    Missing { path: String },
    #[error("permission denied on {path}: add this user to the group that owns it (`sudo usermod -aG dialout $USER`, then log in again)")]
    Permission { path: String },
    #[error("{path} is busy: another program holds it open")]
    Busy { path: String },
    #[error("cannot open {path} at {baud} baud: {detail}")]
    Other {
        path: String,
        baud: u32,
        detail: String,
    },
}

/// How long a read waits for bytes: the longest the protocol's own output (not what
/// [`SerialDevice::write_now`] writes) waits behind it.
const READ_TIMEOUT: Duration = Duration::from_millis(5);
/// How often a lost port is tried again.
const REOPEN_EVERY: Duration = Duration::from_millis(500);

/// Opens `path` at `baud`, 8N1, raw.
pub fn open(path: &str, baud: u32) -> Result<serialport::TTYPort, SerialError> {
    if !std::path::Path::new(path).exists() {
        return Err(SerialError::Missing { path: path.into() });
    }
    serialport::new(path, baud)
        .timeout(READ_TIMEOUT)
        .open_native()
        .map_err(|e| {
            let path = path.to_owned();
            match e.kind() {
                serialport::ErrorKind::NoDevice => SerialError::Missing { path },
                serialport::ErrorKind::Io(std::io::ErrorKind::NotFound) => {
                    SerialError::Missing { path }
                }
                serialport::ErrorKind::Io(std::io::ErrorKind::PermissionDenied) => {
                    SerialError::Permission { path }
                }
                _ if e.description.contains("EBUSY") || e.description.contains("busy") => {
                    SerialError::Busy { path }
                }
                _ => SerialError::Other {
                    path,
                    baud,
                    detail: e.description,
                },
            }
        })
}

/// A device's protocol, as the serial thread drives it: bytes in, bytes out, time passing.
pub trait Protocol: Send + 'static {
    /// Bytes that arrived at `now`.
    fn received(&mut self, bytes: &[u8], now: f64);
    /// Called after every read (or read timeout): the bytes to write now.
    fn tick(&mut self, now: f64, out: &mut Vec<u8>);
    /// The port was lost (or could not be opened) for `why`.
    fn port_lost(&mut self, why: &str);
    /// The port was opened: the bytes to write first (a configuration).
    fn port_opened(&mut self, _out: &mut Vec<u8>) {}
}

/// The port's state, as the thread last saw it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PortState {
    pub open: bool,
    /// Why it is not open (the latest reason), or why it was lost.
    pub problem: Option<String>,
    pub bytes_in: u64,
    pub bytes_out: u64,
    pub reopened: u64,
}

type Writer = Arc<Mutex<Option<serialport::TTYPort>>>;

/// One serial device: its thread, its protocol behind a lock.
pub struct SerialDevice<P: Protocol> {
    pub path: String,
    pub baud: u32,
    shared: Arc<Mutex<(P, PortState)>>,
    /// The open port's writing handle, None while it is not open. Every write holds it, and
    /// takes it before `shared`, so that bytes reach the wire in the order they were made.
    writer: Writer,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl<P: Protocol> SerialDevice<P> {
    /// Starts the device's thread on `path` at `baud`. A port that cannot be opened is no
    /// error here: the thread keeps trying, and [`SerialDevice::state`] says why.
    pub fn start(path: &str, baud: u32, protocol: P, clock: ChairClock) -> Self {
        let shared = Arc::new(Mutex::new((protocol, PortState::default())));
        let writer: Writer = Arc::new(Mutex::new(None));
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (shared, writer, stop) = (shared.clone(), writer.clone(), stop.clone());
            let path = path.to_owned();
            std::thread::Builder::new()
                .name(format!("serial {path}"))
                .spawn(move || run(&path, baud, &shared, &writer, &stop, clock))
                .ok()
        };
        Self {
            path: path.to_owned(),
            baud,
            shared,
            writer,
            stop,
            thread,
        }
    }

    /// The protocol and the port's state, locked.
    pub fn lock(&self) -> MutexGuard<'_, (P, PortState)> {
        self.shared.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Hands the protocol to `make`, and writes the bytes it returns now, from this thread,
    /// rather than after the device thread's next read. Nothing is written while the port is
    /// not open (the protocol knows it is lost); a write that fails is the device thread's
    /// to find and report, on its next read or write.
    pub fn write_now(&self, make: impl FnOnce(&mut P) -> Vec<u8>) {
        let mut writer = lock(&self.writer);
        let mut bytes = make(&mut self.lock().0);
        let _ = flush(&mut writer, &mut bytes, &self.shared, &self.path);
    }
}

impl<P: Protocol> Drop for SerialDevice<P> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Writes `out` on the open port's writing handle (nothing while it is not open), counts
/// the bytes and empties it; why not, when the write failed.
fn flush<P>(
    port: &mut Option<serialport::TTYPort>,
    out: &mut Vec<u8>,
    shared: &Mutex<(P, PortState)>,
    path: &str,
) -> Result<(), String> {
    if let (Some(w), false) = (port.as_mut(), out.is_empty()) {
        w.write_all(out)
            .map_err(|e| format!("writing {path}: {e}"))?;
        lock(shared).1.bytes_out += out.len() as u64;
    }
    out.clear();
    Ok(())
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

fn run<P: Protocol>(
    path: &str,
    baud: u32,
    shared: &Mutex<(P, PortState)>,
    writer: &Mutex<Option<serialport::TTYPort>>,
    stop: &AtomicBool,
    clock: ChairClock,
) {
    let mut buf = [0u8; 1024];
    let mut out = Vec::new();
    let mut opened_once = false;
    while !stop.load(Ordering::Relaxed) {
        let opened = open(path, baud).and_then(|p| {
            let w = p.try_clone_native().map_err(|e| SerialError::Other {
                path: path.to_owned(),
                baud,
                detail: format!("cannot open it a second time for writing: {e}"),
            })?;
            Ok((p, w))
        });
        let mut port = match opened {
            Ok((p, w)) => {
                *lock(writer) = Some(w);
                p
            }
            Err(e) => {
                let why = e.to_string();
                let mut g = lock(shared);
                g.0.port_lost(&why);
                g.1.open = false;
                g.1.problem = Some(why);
                drop(g);
                std::thread::sleep(REOPEN_EVERY);
                continue;
            }
        };
        {
            let mut g = lock(shared);
            g.1.open = true;
            g.1.problem = None;
            if opened_once {
                g.1.reopened += 1;
            }
            g.0.port_opened(&mut out);
        }
        opened_once = true;
        let why = loop {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            // What the port's opening asked for.
            if let Err(why) = flush(&mut lock(writer), &mut out, shared, path) {
                break why;
            }
            let n = match port.read(&mut buf) {
                Ok(0) => 0,
                Ok(n) => n,
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => 0,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => 0,
                Err(e) => break format!("reading {path}: {e}"),
            };
            let now = clock.now_s();
            // The writer first, as every write takes it: what the protocol makes now is
            // written before anything made after it.
            let mut w = lock(writer);
            let mut g = lock(shared);
            if n > 0 {
                g.1.bytes_in += n as u64;
                g.0.received(&buf[..n], now);
            }
            g.0.tick(now, &mut out);
            drop(g);
            if let Err(why) = flush(&mut w, &mut out, shared, path) {
                break why;
            }
        };
        *lock(writer) = None;
        drop(port);
        let mut g = lock(shared);
        g.0.port_lost(&why);
        g.1.open = false;
        g.1.problem = Some(why);
        drop(g);
        out.clear();
        std::thread::sleep(REOPEN_EVERY);
    }
}

/// A pseudo-terminal pair, for a simulated device and the tests: the device's end, and the
/// path the chair opens.
pub fn pty_pair() -> Result<(serialport::TTYPort, String), String> {
    let (mut device, chair) =
        serialport::TTYPort::pair().map_err(|e| format!("cannot make a pseudo-terminal: {e}"))?;
    let path = chair
        .name()
        .ok_or("the pseudo-terminal has no name".to_owned())?;
    // The chair's end is opened again by name; this one may close.
    drop(chair);
    device
        .set_timeout(READ_TIMEOUT)
        .map_err(|e| format!("cannot set the pseudo-terminal's timeout: {e}"))?;
    Ok((device, path))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_device_says_so_and_what_to_do() {
        let e = open("/dev/conav-no-such-port", 115_200).unwrap_err();
        assert!(matches!(e, SerialError::Missing { .. }));
        assert!(e.to_string().contains("plugged in"), "{e}");
        assert!(SerialError::Permission {
            path: "/dev/ttyUSB0".into()
        }
        .to_string()
        .contains("dialout"));
    }
}
