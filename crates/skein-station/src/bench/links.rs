//! `skein bench links`: how fast the station can stream setpoints over real sockets.
//!
//! N receivers (one loopback UDP socket per drone for CRTP; one socket for all N MAVLink
//! vehicles) are drained by a thread that decodes every datagram, so what is counted arrived
//! and parsed. The station side samples each drone's plan and sends a full-state setpoint,
//! round-robin over the drones, as fast as it can for a fixed wall time. Reported: setpoints
//! per second sent and received, and the time from sampling the plan to the datagram handed to
//! the kernel (`sendto` returned), median and p99: the latency the link adds on the station.

use std::{
    net::{SocketAddr, UdpSocket},
    sync::{
        Arc,
        atomic::{AtomicBool, AtomicU64, Ordering},
    },
    time::{Duration, Instant},
};

use serde::Serialize;
use skein_link::{Command, Link, LinkUri, crtp, mav};
use skein_mpc::Plan;
use skein_transport::{TransportOptions, Transports};
use skein_types::Vec3;

/// Which wire format to measure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Wire {
    /// CRTP full-state setpoints, one UDP socket per drone.
    Crtp,
    /// MAVLink SET_POSITION_TARGET_LOCAL_NED, every vehicle on one UDP socket.
    Mavlink,
}

/// Results for one wire format.
#[derive(Debug, Clone, Serialize)]
pub struct LinkThroughput {
    /// Wire format.
    pub wire: Wire,
    /// Drones streamed to.
    pub drones: usize,
    /// Setpoints sent per second (all drones together).
    pub sent_per_s: f64,
    /// Setpoints received and decoded per second.
    pub received_per_s: f64,
    /// Fraction of sent setpoints received.
    pub delivered: f64,
    /// Plan sample to bytes on the wire, median (us).
    pub latency_median_us: f64,
    /// Plan sample to bytes on the wire, 99th percentile (us).
    pub latency_p99_us: f64,
    /// The rate each drone could get at this throughput (Hz).
    pub per_drone_hz: f64,
}

/// Stream to `drones` drones for `seconds` over `wire`.
pub fn run_links(wire: Wire, drones: usize, seconds: f64) -> std::io::Result<LinkThroughput> {
    let stop = Arc::new(AtomicBool::new(false));
    let received = Arc::new(AtomicU64::new(0));
    let (mut links, receivers) = open(wire, drones)?;
    let drain = {
        let (stop, received) = (stop.clone(), received.clone());
        std::thread::spawn(move || drain(wire, &receivers, &stop, &received))
    };
    let plans: Vec<Plan> = (0..drones)
        .map(|i| {
            Plan::brake(0, Vec3::new(i as f64 * 0.1, 0.0, 1.0), Vec3::new(0.5, 0.2, 0.0), Vec3::new(2.0, 2.0, 1.0))
        })
        .collect();
    let mut latencies_us = Vec::new();
    let started = Instant::now();
    let mut sent = 0u64;
    while started.elapsed().as_secs_f64() < seconds {
        for (link, plan) in links.iter_mut().zip(&plans) {
            let t_ns = (sent % 1000) * 1_000_000;
            let t = Instant::now();
            let Ok(sp) = plan.setpoint(t_ns) else { continue };
            if link.send(t_ns, &Command::Setpoint(sp)).is_ok() {
                sent += 1;
            }
            latencies_us.push(t.elapsed().as_secs_f64() * 1e6);
        }
    }
    let elapsed = started.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_millis(100));
    stop.store(true, Ordering::Relaxed);
    let _ = drain.join();
    let got = received.load(Ordering::Relaxed);
    latencies_us.sort_by(f64::total_cmp);
    let pick = |q: f64| latencies_us.get(((latencies_us.len() as f64 - 1.0) * q) as usize).copied().unwrap_or(f64::NAN);
    Ok(LinkThroughput {
        wire,
        drones,
        sent_per_s: sent as f64 / elapsed,
        received_per_s: got as f64 / elapsed,
        delivered: if sent == 0 { 0.0 } else { got as f64 / sent as f64 },
        latency_median_us: pick(0.5),
        latency_p99_us: pick(0.99),
        per_drone_hz: got as f64 / elapsed / drones.max(1) as f64,
    })
}

/// The station's links, and the sockets standing in for the drones.
type Endpoints = (Vec<Box<dyn Link>>, Vec<UdpSocket>);

/// Open both ends for `drones` drones.
fn open(wire: Wire, drones: usize) -> std::io::Result<Endpoints> {
    let local: SocketAddr = ([127, 0, 0, 1], 0).into();
    let mut transports = Transports::new(TransportOptions::default());
    let err = |e: skein_transport::TransportError| std::io::Error::other(e.to_string());
    match wire {
        Wire::Crtp => {
            let mut links = Vec::with_capacity(drones);
            let mut socks = Vec::with_capacity(drones);
            for _ in 0..drones {
                let s = UdpSocket::bind(local)?;
                links.push(transports.open(&LinkUri::CrtpUdp { addr: s.local_addr()? }).map_err(err)?);
                socks.push(s);
            }
            Ok((links, socks))
        }
        Wire::Mavlink => {
            let s = UdpSocket::bind(local)?;
            let addr = s.local_addr()?;
            let links = (1..=drones)
                .map(|i| {
                    let sysid = u8::try_from(i).map_err(|_| std::io::Error::other("at most 254 MAVLink vehicles"))?;
                    transports.open(&LinkUri::MavlinkUdp { addr, sysid, compid: 1, connect: true }).map_err(err)
                })
                .collect::<Result<_, _>>()?;
            Ok((links, vec![s]))
        }
    }
}

/// Receive and decode until told to stop; count the setpoints.
fn drain(wire: Wire, socks: &[UdpSocket], stop: &AtomicBool, received: &AtomicU64) {
    for s in socks {
        let _ = s.set_nonblocking(true);
    }
    let mut codec = mav::MavCodec::new(mav::Endpoint { sysid: 1, compid: 1 }, None);
    let mut buf = [0u8; 512];
    while !stop.load(Ordering::Relaxed) {
        let mut idle = true;
        for s in socks {
            while let Ok(n) = s.recv(&mut buf) {
                idle = false;
                let ok = match wire {
                    Wire::Crtp => u64::from(matches!(crtp::decode(&buf[..n]), Ok(crtp::CrtpMessage::FullState { .. }))),
                    Wire::Mavlink => codec
                        .decode(&buf[..n])
                        .iter()
                        .filter(|f| matches!(f, Ok((_, mav::MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)))))
                        .count() as u64,
                };
                received.fetch_add(ok, Ordering::Relaxed);
            }
        }
        if idle {
            std::thread::sleep(Duration::from_micros(50));
        }
    }
}
