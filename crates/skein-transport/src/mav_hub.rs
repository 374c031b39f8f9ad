//! One MAVLink socket or serial port, shared by every vehicle configured on it.
//!
//! The hub owns the byte pipe and the codec (sequence numbers, signing). Reading drains the
//! pipe, decodes every frame and queues it for the vehicle whose system id sent it; frames from
//! system ids no drone is configured with are dropped and counted. In listen mode (the default
//! for `mavlink+udp`, as a ground station listens on 14540) a vehicle's address is learnt from
//! its first frame; until then nothing can be sent to it.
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

use skein_link::mav::{Endpoint, MavCodec, MavHeader, MavMessage};

use crate::{MavVehicleLink, serial::SerialPipe};

/// Our identity on MAVLink: a ground station (system 255, component 190, MAV_COMP_ID_MISSIONPLANNER).
pub const GCS: Endpoint = Endpoint { sysid: 255, compid: 190 };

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
    peer: Option<SocketAddr>,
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
        inner.vehicles.insert(sysid, VehicleQueue::default());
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
        self.lock().stats
    }
}

impl HubInner {
    /// Read everything the pipe holds and queue each frame for its vehicle.
    pub fn pump(&mut self) -> std::io::Result<()> {
        loop {
            let (n, from) = match &mut self.pipe {
                Pipe::Udp { socket, .. } => match socket.recv_from(&mut self.buf) {
                    Ok((n, from)) => (n, Some(from)),
                    Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(()),
                    Err(e) if e.kind() == ErrorKind::ConnectionRefused => continue,
                    Err(e) => return Err(e),
                },
                Pipe::Serial(port) => match port.read(&mut self.buf)? {
                    0 => return Ok(()),
                    n => (n, None),
                },
            };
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
                if from.is_some() {
                    q.peer = from;
                }
                self.stats.routed += 1;
                q.frames.push_back(Inbound { header, msg, at, from_radio: false });
            }
        }
    }

    /// Queue a radio's frame for every vehicle behind it; false if there is none.
    fn route_radio(&mut self, frame: &Inbound, from: Option<SocketAddr>) -> bool {
        let whole_pipe = matches!(self.pipe, Pipe::Serial(_) | Pipe::Udp { connect: Some(_), .. });
        let mut routed = false;
        for q in self.vehicles.values_mut().filter(|q| whole_pipe || (from.is_some() && q.peer == from)) {
            q.frames.push_back(frame.clone());
            routed = true;
        }
        routed
    }

    /// Frames queued for `sysid`.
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
                    Err(e) => Err(e),
                }
            }
            Pipe::Serial(port) => port.write(&bytes).map(|()| true),
        }
    }
}
