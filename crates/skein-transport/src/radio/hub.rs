//! The radio thread (a current-thread tokio runtime for crazyflie-link), one `LinkContext` for
//! every dongle, and one mocap broadcaster per dongle and channel.

use std::{
    collections::{HashMap, HashSet},
    sync::{
        Arc,
        atomic::{AtomicUsize, Ordering::Relaxed},
        mpsc as std_mpsc,
    },
    time::{Duration, Instant},
};

use crazyflie_link::{
    LinkContext, SharedCrazyradio,
    crazyradio::{self, Channel},
};
use skein_link::{LinkUri, crtp, crtp::telemetry::TelemetryConfig};
use tokio::sync::{mpsc, oneshot};

use super::{
    BROADCAST_ADDRESS, RadioError,
    batch::{FrameBatcher, PosePacket},
    check_rate,
    link::{self, Broadcast, RadioLink, Shared},
};
use crate::{TocStore, crtp_telemetry::LinkTelemetry};

/// Crazyradio's USB vendor and product ids.
const CRAZYRADIO_VID: u16 = 0x1915;
/// See [`CRAZYRADIO_VID`].
const CRAZYRADIO_PID: u16 = 0x7777;
/// How long `open` waits for the dongle and the Crazyflie's link handshake.
const OPEN_TIMEOUT: Duration = Duration::from_secs(10);
/// How long a mocap frame waits for its missing poses after its first one.
const FRAME_WAIT: Duration = Duration::from_millis(2);
/// Poses queued for one channel's broadcaster (a few frames of a large swarm).
const POSE_QUEUE: usize = 256;

/// Keeps the radio thread running while anyone holds it: dropping the last one ends the
/// thread's `block_on`, which drops the runtime and with it every connection and dongle.
#[derive(Debug)]
pub(crate) struct KeepAlive {
    _stop: oneshot::Sender<()>,
}

impl KeepAlive {
    /// Keep the thread that waits on `stop`'s receiver running.
    pub(crate) fn new(stop: oneshot::Sender<()>) -> Self {
        Self { _stop: stop }
    }
}

/// Handles to the radio thread.
#[derive(Clone)]
struct Runtime {
    handle: tokio::runtime::Handle,
    context: Arc<LinkContext>,
    keep: Arc<KeepAlive>,
    /// Zero of the µs clock echo probes carry.
    epoch: Instant,
}

impl Runtime {
    fn start() -> Result<Self, RadioError> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_time()
            .build()
            .map_err(|e| RadioError::Runtime(e.to_string()))?;
        let handle = rt.handle().clone();
        let (stop, stopped) = oneshot::channel::<()>();
        std::thread::Builder::new()
            .name("skein-radio".into())
            .spawn(move || {
                rt.block_on(async {
                    // Resolves (with an error) once every `KeepAlive` is gone.
                    let _ = stopped.await;
                });
            })
            .map_err(|e| RadioError::Runtime(e.to_string()))?;
        Ok(Self {
            handle,
            context: Arc::new(LinkContext::new()),
            keep: Arc::new(KeepAlive::new(stop)),
            epoch: Instant::now(),
        })
    }
}

/// The drones opened on one dongle and channel, and their broadcaster's queue.
struct Group {
    ids: HashSet<u8>,
    drones: Arc<AtomicUsize>,
    poses: mpsc::Sender<Broadcast>,
}

/// Every Crazyradio link of a flight: the radio thread (started at the first `radio://` URI)
/// and the drones per dongle and channel.
#[derive(Default)]
pub(crate) struct RadioHubs {
    runtime: Option<Runtime>,
    groups: HashMap<(u8, u8), Group>,
}

impl std::fmt::Debug for RadioHubs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RadioHubs")
            .field("running", &self.runtime.is_some())
            .field("channels", &self.groups.keys().collect::<Vec<_>>())
            .finish()
    }
}

impl RadioHubs {
    /// Open the Crazyflie `uri` names: the dongle (once per DEVICE), then crazyflie-link's
    /// connection. Waits for both (at most [`OPEN_TIMEOUT`]); never waits afterwards.
    pub fn open(
        &mut self,
        uri: &LinkUri,
        telemetry: Option<TelemetryConfig>,
        tocs: TocStore,
    ) -> Result<RadioLink, RadioError> {
        let telemetry = LinkTelemetry::new(telemetry, tocs).map_err(|e| RadioError::Link(e.to_string()))?;
        let LinkUri::Radio { device, channel, address, .. } = uri else {
            return Err(RadioError::Link(format!("{uri}: not a radio:// URI")));
        };
        let (device, channel, id) = (*device, *channel, address[4]);
        check_rate(uri)?;
        let radio_channel = Channel::from_number(channel).map_err(|e| RadioError::Link(format!("{e}")))?;
        if self.groups.get(&(device, channel)).is_some_and(|g| g.ids.contains(&id)) {
            return Err(RadioError::DuplicateId(id));
        }
        if !self.groups.keys().any(|(d, _)| *d == device) {
            probe_dongle(device)?;
        }
        let rt = match &self.runtime {
            Some(rt) => rt.clone(),
            None => self.runtime.insert(Runtime::start()?).clone(),
        };
        let group = self.groups.entry((device, channel)).or_insert_with(|| {
            let (poses, queue) = mpsc::channel(POSE_QUEUE);
            let drones = Arc::new(AtomicUsize::new(0));
            rt.handle.spawn(broadcaster(radio_channel, queue, drones.clone()));
            Group { ids: HashSet::new(), drones, poses }
        });

        let (uplink, uplink_rx) = mpsc::channel(link::UPLINK_QUEUE);
        let (downlink_tx, downlink) = mpsc::channel(link::DOWNLINK_QUEUE);
        let shared = Arc::new(Shared::default());
        let (reply, replied) = std_mpsc::sync_channel(1);
        let connecting = connect(
            rt.context.clone(),
            device,
            uri.to_string(),
            link::Pumps { uplink: uplink_rx, downlink: downlink_tx, shared: shared.clone(), epoch: rt.epoch },
            group.poses.clone(),
        );
        rt.handle.spawn(async move {
            let _ = reply.send(connecting.await);
        });
        match replied.recv_timeout(OPEN_TIMEOUT) {
            Ok(result) => result?,
            Err(std_mpsc::RecvTimeoutError::Timeout) => return Err(RadioError::Timeout(OPEN_TIMEOUT.as_secs())),
            Err(std_mpsc::RecvTimeoutError::Disconnected) => {
                return Err(RadioError::Runtime("crazyflie-link stopped while opening (see the log)".into()));
            }
        }
        group.ids.insert(id);
        group.drones.fetch_add(1, Relaxed);
        Ok(RadioLink::new(
            link::Uplinks { own: uplink, poses: group.poses.clone(), drones: group.drones.clone() },
            downlink,
            shared,
            id,
            telemetry,
            rt.keep,
        ))
    }
}

/// On the radio thread: open the dongle and the connection, then start the link's pumps and
/// lend the dongle to the channel's broadcaster. A panic in crazyflie-link ends only this task.
async fn connect(
    context: Arc<LinkContext>,
    device: u8,
    uri: String,
    pumps: link::Pumps,
    poses: mpsc::Sender<Broadcast>,
) -> Result<(), RadioError> {
    // Holding the dongle makes crazyflie-link's `open_link` reuse it, not reopen it.
    let radio = context.get_radio(usize::from(device)).await.map_err(|e| radio_error(device, e))?;
    let connection = context.open_link(&uri).await.map_err(|e| radio_error(device, e))?;
    let _ = poses.send(Broadcast::Radio(radio)).await;
    link::start(connection, pumps);
    Ok(())
}

/// Check what crazyflie-link would otherwise find out by panicking (rusb's global libusb
/// context panics where libusb cannot start, e.g. without `/dev/bus/usb`): libusb starts, the
/// DEVICE-th Crazyradio is plugged in, and this user may open it.
fn probe_dongle(device: u8) -> Result<(), RadioError> {
    use rusb::UsbContext;
    let usb = |e: rusb::Error| match e {
        rusb::Error::Access => RadioError::Access { device },
        e => RadioError::Usb { device, reason: e.to_string() },
    };
    let context = rusb::Context::new().map_err(|e| RadioError::Usb {
        device,
        reason: format!("libusb could not start ({e}): no USB devices visible here (a container needs /dev/bus/usb)"),
    })?;
    let mut seen = 0;
    for candidate in context.devices().map_err(usb)?.iter() {
        let Ok(desc) = candidate.device_descriptor() else { continue };
        if (desc.vendor_id(), desc.product_id()) != (CRAZYRADIO_VID, CRAZYRADIO_PID) {
            continue;
        }
        if seen == device {
            return candidate.open().map(drop).map_err(usb);
        }
        seen += 1;
    }
    Err(RadioError::NoDongle { device })
}

/// A typed error for what crazyflie-link (or crazyradio and libusb under it) reported.
fn radio_error(device: u8, e: crazyflie_link::Error) -> RadioError {
    use crazyflie_link::Error as Link;
    match e {
        Link::CrazyradioError(crazyradio::Error::NotFound) => RadioError::NoDongle { device },
        Link::CrazyradioError(crazyradio::Error::UsbError(rusb::Error::Access))
        | Link::USBSubsystemError(rusb::Error::Access) => RadioError::Access { device },
        Link::CrazyradioError(crazyradio::Error::UsbError(u)) | Link::USBSubsystemError(u) => {
            RadioError::Usb { device, reason: u.to_string() }
        }
        Link::CrazyradioError(other) => RadioError::Usb { device, reason: other.to_string() },
        other => RadioError::Link(other.to_string()),
    }
}

/// One channel's mocap broadcaster: batches each frame's poses and sends them packed to the
/// broadcast address without ack, on the dongle the channel's first connection lent it.
async fn broadcaster(channel: Channel, mut queue: mpsc::Receiver<Broadcast>, drones: Arc<AtomicUsize>) {
    let mut radio: Option<SharedCrazyradio> = None;
    let mut batch = FrameBatcher::default();
    let mut deadline: Option<tokio::time::Instant> = None;
    loop {
        let next = match deadline {
            Some(at) => match tokio::time::timeout_at(at, queue.recv()).await {
                Ok(next) => next,
                Err(_) => {
                    deadline = None;
                    send_packed(radio.as_ref(), channel, batch.flush());
                    continue;
                }
            },
            None => queue.recv().await,
        };
        match next {
            None => break,
            Some(Broadcast::Radio(r)) => {
                radio.get_or_insert(r);
            }
            Some(Broadcast::Pose { t_ns, pose, shared }) => {
                let open = batch.frame();
                let packets = batch.push(t_ns, pose, shared, drones.load(Relaxed));
                send_packed(radio.as_ref(), channel, packets);
                deadline = match batch.frame() {
                    None => None,
                    Some(now_open) if Some(now_open) == open => deadline,
                    Some(_) => Some(tokio::time::Instant::now() + FRAME_WAIT),
                };
            }
        }
    }
    send_packed(radio.as_ref(), channel, batch.flush());
}

/// Send each packet on its own clone of the dongle (so one frame's packets queue on the radio
/// together, not one after another behind every connection's traffic). A packet that cannot be
/// encoded or sent counts as lost for each drone it carried; without acks nothing counts acked.
fn send_packed(radio: Option<&SharedCrazyradio>, channel: Channel, packets: Vec<PosePacket<Arc<Shared>>>) {
    for PosePacket { message, tags } in packets {
        let (Some(radio), Ok(bytes)) = (radio, crtp::encode(&message)) else {
            tags.iter().for_each(|s| s.lose(1));
            continue;
        };
        let mut radio = radio.clone();
        tokio::spawn(async move {
            if radio.send_packet_no_ack_async(channel, BROADCAST_ADDRESS, bytes).await.is_err() {
                tags.iter().for_each(|s| s.lose(1));
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rate_crazyflie_link_cannot_set_is_refused_before_any_usb() {
        let mut hubs = RadioHubs::default();
        let uri: LinkUri = "radio://0/80/250K/E7E7E7E7E7".parse().unwrap();
        assert_eq!(hubs.open(&uri, None, TocStore::in_memory()).unwrap_err(), RadioError::Rate("250K"));
        assert!(hubs.runtime.is_none(), "no radio thread for a refused URI");
        let udp: LinkUri = "udp://127.0.0.1:19850".parse().unwrap();
        assert!(matches!(hubs.open(&udp, None, TocStore::in_memory()), Err(RadioError::Link(_))));
    }

    /// Run by hand on a machine without a Crazyradio: `cargo test -p skein-transport --features
    /// radio -- --ignored`. (With a dongle plugged in it would open it and call a Crazyflie.)
    #[test]
    #[ignore = "touches USB; run where no Crazyradio is plugged in"]
    fn no_dongle_is_a_typed_error_at_open() {
        let mut hubs = RadioHubs::default();
        let uri: LinkUri = "radio://7/80/2M/E7E7E7E7E7".parse().unwrap();
        let err = hubs.open(&uri, None, TocStore::in_memory()).unwrap_err();
        println!("{err}");
        assert!(matches!(err, RadioError::NoDongle { device: 7 } | RadioError::Usb { device: 7, .. }), "{err:?}");
        assert!(hubs.runtime.is_none(), "no radio thread without a dongle");
    }
}
