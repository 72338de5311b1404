//! The VLP-16 live: its data and position ports bound on the chair's network interface,
//! read without blocking, each datagram stamped on arrival with the chair's clock.
//!
//! The receive buffers are sized for bursts (a VLP-16 sends about 754 data packets a second,
//! 0.9 MB/s: 4 MB holds over four seconds of them while the process is busy); a packet the
//! kernel still drops shows as a gap in the sensor's own stamps, counted in
//! [`crate::Vlp16Stats::lost`].

use std::net::{SocketAddr, UdpSocket};

use socket2::{Domain, Protocol, Socket, Type};

use crate::velodyne::{DATA_PACKET_BYTES, POSITION_PACKET_BYTES};
use crate::Vlp16;

/// The receive buffer asked of the kernel for each port.
pub const RECEIVE_BUFFER_BYTES: usize = 4 << 20;

/// Why the sensor's ports could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum UdpError {
    #[error(
        "cannot listen for the LiDAR on UDP {addr}: {error} (is another driver already on \
         this port? a port under 1024 needs privileges)"
    )]
    Bind {
        addr: SocketAddr,
        error: std::io::Error,
    },
    #[error("reading the LiDAR's UDP port {addr}: {error}")]
    Receive {
        addr: SocketAddr,
        error: std::io::Error,
    },
}

/// The sensor's two ports.
pub struct UdpSource {
    sockets: Vec<(u16, SocketAddr, UdpSocket)>,
    buf: Vec<u8>,
    /// Datagrams of a size no VLP-16 sends, skipped (the driver would refuse them too).
    pub odd_sizes: u64,
}

fn bind(addr: SocketAddr) -> Result<UdpSocket, UdpError> {
    let error = |error| UdpError::Bind { addr, error };
    let socket =
        Socket::new(Domain::for_address(addr), Type::DGRAM, Some(Protocol::UDP)).map_err(error)?;
    socket.set_reuse_address(true).map_err(error)?;
    // Asked for; the kernel may give less (net.core.rmem_max), which the stamps' gaps show.
    let _ = socket.set_recv_buffer_size(RECEIVE_BUFFER_BYTES);
    socket.bind(&addr.into()).map_err(error)?;
    socket.set_nonblocking(true).map_err(error)?;
    Ok(socket.into())
}

impl UdpSource {
    /// Binds the data port and, if given, the position port on `ip` (the sensor sends to
    /// the broadcast address or to this computer's).
    pub fn bind(
        ip: std::net::IpAddr,
        data_port: u16,
        position_port: Option<u16>,
    ) -> Result<Self, UdpError> {
        let mut sockets = Vec::new();
        for port in std::iter::once(data_port).chain(position_port) {
            let addr = SocketAddr::new(ip, port);
            let socket = bind(addr)?;
            let local = socket.local_addr().unwrap_or(addr);
            sockets.push((local.port(), local, socket));
        }
        Ok(Self {
            sockets,
            buf: vec![0u8; 2048],
            odd_sizes: 0,
        })
    }

    /// The ports bound (the data port first), as the kernel gave them (0 picks a free one).
    pub fn ports(&self) -> Vec<u16> {
        self.sockets.iter().map(|(p, _, _)| *p).collect()
    }

    /// Hands every datagram waiting on the ports to `driver`, stamped `now()` on arrival;
    /// the number taken. A refused packet is counted by the driver, never an error here.
    pub fn poll(&mut self, driver: &mut Vlp16, now: impl Fn() -> f64) -> Result<usize, UdpError> {
        let mut taken = 0;
        for (port, addr, socket) in &self.sockets {
            loop {
                match socket.recv_from(&mut self.buf) {
                    Ok((n, _)) => {
                        let t = now();
                        if n != DATA_PACKET_BYTES && n != POSITION_PACKET_BYTES {
                            self.odd_sizes += 1;
                        }
                        let _ = driver.datagram(*port, &self.buf[..n], t);
                        taken += 1;
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(error) => return Err(UdpError::Receive { addr: *addr, error }),
                }
            }
        }
        Ok(taken)
    }
}
