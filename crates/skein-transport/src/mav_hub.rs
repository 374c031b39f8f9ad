//! One MAVLink socket or serial port, shared by every vehicle configured on it.
//!
//! The hub owns the byte pipe and the codec (sequence numbers, signing). Reading takes what the
//! pipe holds, up to [`MAX_DATAGRAMS_PER_PUMP`] datagrams and [`MAX_BYTES_PER_PUMP`] bytes a
//! call (a flood waits in the kernel, which drops its excess, and the flight loop gets its
//! turn), decodes every frame and queues it for the vehicle whose system id sent it; frames
//! from system ids no drone is configured with are dropped and counted. In listen mode (the
//! default for `mavlink+udp`, as a ground station listens on 14540) a vehicle's address is
//! learnt from its first frame and then **pinned**: frames claiming its system id from any
//! other address are dropped and counted as spoofed (`HubStats::spoofed`, and the vehicle's
//! link reports itself compromised); with `&connect` the configured address is the vehicle's
//! from the start. Until the address is known nothing can be sent to the vehicle.
//!
//! A telemetry radio on the pipe (a SiK radio on the station's serial port, or behind a router
//! on UDP) injects RADIO_STATUS under a system id of its own ('3' = 51 for SiK). Such a frame,
//! from a system id no drone is configured with, describes the pipe, not one vehicle: it is
//! passed to every vehicle behind it (serial, or UDP in `connect` mode: all vehicles; a UDP
//! listener: the vehicles whose frames come from the same address), marked `from_radio`.

use std::{
    collections::{HashMap, VecDeque},
    io::ErrorKind,
    net::{SocketAddr, UdpSocket},
    sync::{Arc, Mutex, MutexGuard},
    time::{Instant, SystemTime, UNIX_EPOCH},
};

use skein_link::mav::{CodecStats, Endpoint, MavCodec, MavHeader, MavMessage};

use crate::{MavVehicleLink, serial::SerialPipe};

/// Our identity on MAVLink: a ground station (system 255, component 190, MAV_COMP_ID_MISSIONPLANNER).
pub const GCS: Endpoint = Endpoint { sysid: 255, compid: 190 };

/// Most datagrams (or serial reads) one pump takes from the pipe.
pub const MAX_DATAGRAMS_PER_PUMP: usize = 64;

/// Most bytes one pump takes from the pipe.
pub const MAX_BYTES_PER_PUMP: usize = 64 * 1024;

/// Most frames waiting for one vehicle's link to poll; older ones are dropped beyond it.
pub const MAX_QUEUED_FRAMES: usize = 1024;

/// Counters of a hub.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HubStats {
    /// Frames from system ids no drone is configured with, dropped.
    pub unknown_sysid: u64,
    /// Frames that did not decode (CRC, unknown id, refused signature, MAVLink 1 when signing).
    pub rejected: u64,
    /// Frames decoded and routed to a vehicle.
    pub routed: u64,
    /// RADIO_STATUS frames of a telemetry radio (a system id no drone uses) passed to the
    /// vehicles behind it.
    pub radio: u64,
    /// Frames claiming a configured vehicle's system id from another address than the one
    /// pinned for it: dropped.
    pub spoofed: u64,
    /// Frames dropped because a vehicle's queue was full (its link not polled).
    pub overflow: u64,
    /// Bytes that were no frame (garbage, or a frame whose CRC failed).
    pub garbage_bytes: u64,
    /// Pumps that stopped at their datagram or byte budget (more may have been waiting).
    pub budget_hits: u64,
    /// Transient socket errors (ICMP answers, unreachable routes), read and sent past.
    pub socket_errors: u64,
}

/// Someone else speaking as a vehicle: the frames refused and the first address they came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Spoofing {
    /// Frames dropped.
    pub frames: u64,
    /// The vehicle's pinned address.
    pub pinned: SocketAddr,
    /// Where the first spoofed frame came from.
    pub from: SocketAddr,
}

/// A frame received for one vehicle.
#[derive(Debug, Clone)]
pub(crate) struct Inbound {
    pub header: MavHeader,
    pub msg: MavMessage,
    pub at: Instant,
    /// A telemetry radio's RADIO_STATUS, about the pipe rather than from the vehicle.
    pub from_radio: bool,
}

#[derive(Debug, Default)]
pub(crate) struct VehicleQueue {
    pub frames: VecDeque<Inbound>,
    /// The vehicle's address, pinned at its first frame (or configured, with `connect`).
    peer: Option<SocketAddr>,
    /// Frames for this system id from elsewhere.
    pub spoofing: Option<Spoofing>,
}

impl VehicleQueue {
    /// Queue `frame`, dropping the oldest beyond [`MAX_QUEUED_FRAMES`]; false if one was.
    fn push(&mut self, frame: Inbound) -> bool {
        let full = self.frames.len() >= MAX_QUEUED_FRAMES;
        if full {
            self.frames.pop_front();
        }
        self.frames.push_back(frame);
        !full
    }

    /// Whether a frame from `from` may speak for this vehicle; pins the first address seen.
    /// Counts and remembers a refusal.
    fn admits(&mut self, from: Option<SocketAddr>) -> bool {
        let Some(from) = from else { return true };
        let pinned = *self.peer.get_or_insert(from);
        if pinned == from {
            return true;
        }
        let s = self.spoofing.get_or_insert(Spoofing { frames: 0, pinned, from });
        s.frames += 1;
        false
    }
}

#[derive(Debug)]
enum Pipe {
    Udp { socket: UdpSocket, connect: Option<SocketAddr> },
    Serial(SerialPipe),
}

#[derive(Debug)]
pub(crate) struct HubInner {
    pipe: Pipe,
    codec: MavCodec,
    vehicles: HashMap<u8, VehicleQueue>,
    stats: HubStats,
    buf: Vec<u8>,
}

/// A shared MAVLink socket or serial port (cheap to clone).
#[derive(Debug, Clone)]
pub struct MavHub(Arc<Mutex<HubInner>>);

/// Unix time (ns) for signing timestamps.
fn unix_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

impl MavHub {
    /// A UDP hub: listen on `addr`, or with `connect` send to `addr` from an ephemeral port.
    pub fn udp(addr: SocketAddr, connect: bool, key: Option<[u8; 32]>) -> std::io::Result<Self> {
        let socket = if connect {
            let any: SocketAddr = if addr.is_ipv4() { ([0, 0, 0, 0], 0).into() } else { ([0u16; 8], 0).into() };
            UdpSocket::bind(any)?
        } else {
            UdpSocket::bind(addr)?
        };
        socket.set_nonblocking(true)?;
        let pipe = Pipe::Udp { socket, connect: connect.then_some(addr) };
        Ok(Self::with_pipe(pipe, key))
    }

    /// A serial hub on `path` at `baud`.
    pub fn serial(path: &str, baud: u32, key: Option<[u8; 32]>) -> Result<Self, String> {
        Ok(Self::with_pipe(Pipe::Serial(SerialPipe::open(path, baud)?), key))
    }

    fn with_pipe(pipe: Pipe, key: Option<[u8; 32]>) -> Self {
        let inner = HubInner {
            pipe,
            codec: MavCodec::new(GCS, key),
            vehicles: HashMap::new(),
            stats: HubStats::default(),
            buf: vec![0; 4096],
        };
        Self(Arc::new(Mutex::new(inner)))
    }

    pub(crate) fn lock(&self) -> MutexGuard<'_, HubInner> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The link to vehicle `sysid` (component `compid`); `None` if that system id is taken.
    pub fn vehicle(&self, sysid: u8, compid: u8) -> Option<MavVehicleLink> {
        let mut inner = self.lock();
        if inner.vehicles.contains_key(&sysid) {
            return None;
        }
        let peer = match inner.pipe {
            Pipe::Udp { connect, .. } => connect,
            Pipe::Serial(_) => None,
        };
        inner.vehicles.insert(sysid, VehicleQueue { peer, ..VehicleQueue::default() });
        drop(inner);
        Some(MavVehicleLink::new(self.clone(), Endpoint { sysid, compid }))
    }

    /// The UDP socket's local address (`None` for serial).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match &self.lock().pipe {
            Pipe::Udp { socket, .. } => socket.local_addr().ok(),
            Pipe::Serial(_) => None,
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> HubStats {
        let inner = self.lock();
        HubStats { garbage_bytes: inner.codec.stats().garbage_bytes, ..inner.stats }
    }

    /// The codec's counters (frames, errors, garbage and CRC bytes).
    pub fn codec_stats(&self) -> CodecStats {
        self.lock().codec.stats()
    }
}

impl HubInner {
    /// Read what the pipe holds, within this pump's budget, and queue each frame for its
    /// vehicle.
    pub fn pump(&mut self) -> std::io::Result<()> {
        let mut bytes = 0;
        for _ in 0..MAX_DATAGRAMS_PER_PUMP {
            let Some((n, from)) = self.read()? else { return Ok(()) };
            self.route(n, from);
            bytes += n;
            if bytes >= MAX_BYTES_PER_PUMP {
                break;
            }
        }
        self.stats.budget_hits += 1;
        Ok(())
    }

    /// One datagram or serial read into `buf`: its length and sender; `None` when nothing waits.
    /// A transient error (an earlier datagram's ICMP answer, a route gone) reads nothing.
    fn read(&mut self) -> std::io::Result<Option<(usize, Option<SocketAddr>)>> {
        match &mut self.pipe {
            Pipe::Udp { socket, .. } => match socket.recv_from(&mut self.buf) {
                Ok((n, from)) => Ok(Some((n, Some(from)))),
                Err(e) if e.kind() == ErrorKind::WouldBlock => Ok(None),
                Err(e) if crate::transient::is_transient(&e) => {
                    self.stats.socket_errors += 1;
                    Ok(None)
                }
                Err(e) => Err(e),
            },
            Pipe::Serial(port) => match port.read(&mut self.buf)? {
                0 => Ok(None),
                n => Ok(Some((n, None))),
            },
        }
    }

    /// Decode the `n` bytes in `buf` from `from` and queue their frames.
    fn route(&mut self, n: usize, from: Option<SocketAddr>) {
        let at = Instant::now();
        let frames = match self.pipe {
            Pipe::Udp { .. } => self.codec.decode_datagram(&self.buf[..n]),
            Pipe::Serial(_) => self.codec.decode(&self.buf[..n]),
        };
        for frame in frames {
            let Ok((header, msg)) = frame else {
                self.stats.rejected += 1;
                continue;
            };
            let q = u8::try_from(header.system_id).ok().and_then(|id| self.vehicles.get_mut(&id));
            let Some(q) = q else {
                let radio = matches!(msg, MavMessage::RADIO_STATUS(_));
                if radio && self.route_radio(&Inbound { header, msg, at, from_radio: true }, from) {
                    self.stats.radio += 1;
                } else {
                    self.stats.unknown_sysid += 1;
                }
                continue;
            };
            if !q.admits(from) {
                self.stats.spoofed += 1;
                continue;
            }
            self.stats.routed += 1;
            if !q.push(Inbound { header, msg, at, from_radio: false }) {
                self.stats.overflow += 1;
            }
        }
    }

    /// Queue a radio's frame for every vehicle behind it; false if there is none.
    fn route_radio(&mut self, frame: &Inbound, from: Option<SocketAddr>) -> bool {
        let whole_pipe = matches!(self.pipe, Pipe::Serial(_) | Pipe::Udp { connect: Some(_), .. });
        let mut routed = false;
        for q in self.vehicles.values_mut().filter(|q| whole_pipe || (from.is_some() && q.peer == from)) {
            if !q.push(frame.clone()) {
                self.stats.overflow += 1;
            }
            routed = true;
        }
        routed
    }

    /// Frames queued for `sysid`, and who else spoke as it.
    pub fn queue(&mut self, sysid: u8) -> Option<&mut VehicleQueue> {
        self.vehicles.get_mut(&sysid)
    }

    /// Encode `msg` and send it to vehicle `sysid`. `Ok(false)`: its address is not known yet.
    pub fn send(&mut self, sysid: u8, msg: &MavMessage) -> std::io::Result<bool> {
        let bytes = self.codec.encode(msg, unix_ns()).map_err(std::io::Error::other)?;
        match &mut self.pipe {
            Pipe::Udp { socket, connect } => {
                let Some(to) = connect.or_else(|| self.vehicles.get(&sysid).and_then(|q| q.peer)) else {
                    return Ok(false);
                };
                match socket.send_to(&bytes, to) {
                    Ok(_) => Ok(true),
                    Err(e) if e.kind() == ErrorKind::WouldBlock => Ok(false),
                    Err(e) if crate::transient::is_transient(&e) => {
                        self.stats.socket_errors += 1;
                        Ok(false)
                    }
                    Err(e) => Err(e),
                }
            }
            Pipe::Serial(port) => port.write(&bytes).map(|()| true),
        }
    }
}
