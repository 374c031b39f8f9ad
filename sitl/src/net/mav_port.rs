//! A simulated PX4 or ArduPilot vehicle behind a UDP socket speaking MAVLink 2: it sends its
//! heartbeat, SYS_STATUS and BATTERY_STATUS (a 4S pack, from the world's battery), and
//! EXTENDED_SYS_STATE, LOCAL_POSITION_NED and its STATUSTEXTs, to the station's address (as PX4
//! SITL sends to 14540), answers commands, and flies streamed setpoints only in offboard/GUIDED
//! mode. Texts said while the link is down wait (and go stale after 5 s, `px4::news`). Disarmed, its motors are off; a vehicle spawned
//! hovering is held at its spawn point until it is first armed (so the station can arm it
//! there). Inside its `link_faults` windows datagrams are dropped both ways.

use std::{
    io::ErrorKind,
    net::{SocketAddr, UdpSocket},
    time::{SystemTime, UNIX_EPOCH},
};

use skein_link::mav::{Autopilot, Endpoint, MavCodec};
use skein_types::{Setpoint, State, Vec3};

use crate::{Drive, SitlWorld, px4::Px4Model};

/// Heartbeat, SYS_STATUS and BATTERY_STATUS period (ns).
const SLOW_PERIOD_NS: u64 = 1_000_000_000;
/// EXTENDED_SYS_STATE period (ns): 5 Hz.
const EXTENDED_PERIOD_NS: u64 = 200_000_000;
/// LOCAL_POSITION_NED period (ns): 50 Hz.
const POSITION_PERIOD_NS: u64 = 20_000_000;

/// Counters of one simulated MAVLink vehicle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MavPortStats {
    /// Frames received and decoded.
    pub received: u64,
    /// Frames that did not decode (or were refused by signing).
    pub rejected: u64,
    /// Frames sent.
    pub sent: u64,
    /// Datagrams dropped by a link fault (received and not read, or telemetry not sent).
    pub dropped: u64,
}

/// Drone `index` of the world as a MAVLink vehicle.
#[derive(Debug)]
pub struct MavPort {
    index: usize,
    socket: UdpSocket,
    station: SocketAddr,
    codec: MavCodec,
    model: Px4Model,
    hold_world: Vec3,
    held: bool,
    link_up: bool,
    next_slow_ns: u64,
    next_extended_ns: u64,
    next_position_ns: u64,
    buf: Vec<u8>,
    stats: MavPortStats,
}

fn unix_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

impl MavPort {
    /// Drone `index`, system `sysid`, sending to `station`; `held` keeps it at `start_world`
    /// until first armed (a vehicle spawned hovering).
    pub fn bind(
        index: usize,
        station: SocketAddr,
        sysid: u8,
        autopilot: Autopilot,
        start_world: Vec3,
        held: bool,
        signing_key: Option<[u8; 32]>,
    ) -> std::io::Result<Self> {
        let any: SocketAddr = if station.is_ipv4() { ([127, 0, 0, 1], 0).into() } else { ([0u16; 8], 0).into() };
        let socket = UdpSocket::bind(any)?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            index,
            socket,
            station,
            codec: MavCodec::new(Endpoint { sysid, compid: 1 }, signing_key),
            model: Px4Model::new(autopilot, Endpoint { sysid, compid: 1 }),
            hold_world: start_world,
            held,
            link_up: true,
            next_slow_ns: 0,
            next_extended_ns: 0,
            next_position_ns: 0,
            buf: vec![0; 2048],
            stats: MavPortStats::default(),
        })
    }

    /// The vehicle's local address.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Counters so far.
    pub fn stats(&self) -> MavPortStats {
        self.stats
    }

    /// The vehicle's MAVLink behaviour (mode, arming, failsafes).
    pub fn model(&self) -> &Px4Model {
        &self.model
    }

    fn send(&mut self, msg: &skein_link::mav::MavMessage) {
        if !self.link_up {
            self.stats.dropped += 1;
            return;
        }
        let Ok(bytes) = self.codec.encode(msg, unix_ns()) else { return };
        if self.socket.send_to(&bytes, self.station).is_ok() {
            self.stats.sent += 1;
        }
    }

    /// Handle every frame that has arrived, at the world's current time.
    pub fn pump(&mut self, world: &mut SitlWorld) {
        let t = world.t_ns();
        self.link_up = world.link_up(self.index);
        loop {
            let n = match self.socket.recv_from(&mut self.buf) {
                Ok((n, _)) => n,
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::ConnectionRefused => continue,
                Err(e) => {
                    tracing::warn!(drone = self.index, error = %e, "SITL MAVLink socket");
                    break;
                }
            };
            if !self.link_up {
                self.stats.dropped += 1;
                continue;
            }
            let frames = self.codec.decode_datagram(&self.buf[..n]);
            for frame in frames {
                match frame {
                    Ok((from, msg)) => {
                        self.stats.received += 1;
                        for reply in self.model.on_message(t, &from, &msg) {
                            self.send(&reply);
                        }
                    }
                    Err(_) => self.stats.rejected += 1,
                }
            }
        }
        self.apply(world, t);
    }

    /// Fly the model's setpoint, hold where the vehicle was when it stopped being offboard, or
    /// stop the motors when disarmed.
    fn apply(&mut self, world: &mut SitlWorld, t: u64) {
        let Some(cf) = world.drones().get(self.index) else { return };
        let (s, on_floor) = (cf.state, cf.on_floor());
        self.model.set_state(&State { pos_world: s.pos_world, vel_world: s.vel_world });
        self.model.set_on_floor(on_floor);
        self.model.tick(t);
        self.held &= !self.model.armed();
        let drive = if self.held || self.model.armed() {
            match self.model.active_setpoint(t) {
                Some(sp) => {
                    self.hold_world = s.pos_world;
                    Drive::Track(sp)
                }
                None => match Setpoint::hover(self.hold_world) {
                    Ok(sp) => Drive::Track(sp),
                    Err(_) => Drive::MotorsOff,
                },
            }
        } else {
            self.hold_world = s.pos_world;
            Drive::MotorsOff
        };
        world.drive(self.index, drive);
    }

    /// Send the telemetry that is due.
    pub fn tick(&mut self, world: &mut SitlWorld) {
        let t = world.t_ns();
        self.link_up = world.link_up(self.index);
        let time_boot_ms = u32::try_from(t / 1_000_000).unwrap_or(u32::MAX);
        if t >= self.next_slow_ns {
            self.next_slow_ns = t + SLOW_PERIOD_NS;
            let hb = self.model.heartbeat();
            self.send(&hb);
            let cell_v = world.battery_v(self.index).unwrap_or(f64::NAN);
            let status = self.model.sys_status(cell_v);
            self.send(&status);
            let battery = self.model.battery_status(cell_v);
            self.send(&battery);
        }
        if self.link_up {
            for text in self.model.status_texts(t) {
                self.send(&text);
            }
        }
        if t >= self.next_extended_ns {
            self.next_extended_ns = t + EXTENDED_PERIOD_NS;
            let ext = self.model.extended_sys_state();
            self.send(&ext);
        }
        if t >= self.next_position_ns {
            self.next_position_ns = t + POSITION_PERIOD_NS;
            let s = world.drones()[self.index].state;
            let state = State { pos_world: s.pos_world, vel_world: s.vel_world };
            let msg = self.model.local_position(&state, time_boot_ms);
            self.send(&msg);
        }
        self.apply(world, t);
    }
}
