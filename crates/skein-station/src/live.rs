//! Live view: the flight's channels served over Foxglove's WebSocket protocol
//! (`foxglove.websocket.v1`), so the Foxglove app shows a flight while it happens.
//!
//! The server advertises every channel the flight log has (same topics, schemas and JSON
//! payloads), answers `subscribe`/`unsubscribe`, and sends each message as a binary frame
//! `[0x01][u32 subscription id][u64 log time ns][JSON]`, little-endian.

use std::{collections::HashMap, net::SocketAddr, sync::Arc};

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use skein_log::SchemaId;
use tokio::{
    net::{TcpListener, TcpStream},
    sync::{broadcast, watch},
};
use tokio_tungstenite::tungstenite::{
    Message,
    handshake::server::{Request, Response},
    http::HeaderValue,
};

/// The WebSocket subprotocol of the Foxglove app.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// One advertised channel.
#[derive(Debug, Clone, PartialEq)]
struct Channel {
    id: u32,
    topic: String,
    schema: SchemaId,
}

/// What the flight hands to connected clients.
#[derive(Debug, Clone)]
enum Event {
    Advertise(Channel),
    Message { channel: u32, t_ns: u64, data: Arc<[u8]> },
}

/// Handle to a running live server; publishing never blocks the flight (slow clients miss
/// messages rather than hold the loop up).
#[derive(Debug)]
pub struct LiveServer {
    addr: SocketAddr,
    events: broadcast::Sender<Event>,
    channels: HashMap<String, u32>,
    known: watch::Sender<Vec<Channel>>,
}

impl LiveServer {
    /// Listen on `addr` (e.g. 127.0.0.1:8765) and serve clients from a background task.
    pub async fn start(addr: SocketAddr) -> std::io::Result<Self> {
        let listener = TcpListener::bind(addr).await?;
        let addr = listener.local_addr()?;
        let (events, _) = broadcast::channel(4096);
        let (known, _) = watch::channel(Vec::new());
        let (ev, kn) = (events.clone(), known.subscribe());
        tokio::spawn(async move {
            while let Ok((stream, _)) = listener.accept().await {
                tokio::spawn(serve(stream, ev.subscribe(), kn.clone()));
            }
        });
        Ok(Self { addr, events, channels: HashMap::new(), known })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Publish a JSON message on `topic` (advertised on first use).
    pub fn publish(&mut self, topic: &str, schema: SchemaId, t_ns: u64, data: &[u8]) {
        let channel = match self.channels.get(topic) {
            Some(id) => *id,
            None => {
                let id = self.channels.len() as u32 + 1;
                self.channels.insert(topic.to_string(), id);
                let ch = Channel { id, topic: topic.to_string(), schema };
                self.known.send_modify(|k| k.push(ch.clone()));
                let _ = self.events.send(Event::Advertise(ch));
                id
            }
        };
        let _ = self.events.send(Event::Message { channel, t_ns, data: Arc::from(data) });
    }
}

fn advertise(channels: &[Channel]) -> Message {
    let list: Vec<Value> = channels
        .iter()
        .map(|c| {
            json!({
                "id": c.id,
                "topic": c.topic,
                "encoding": "json",
                "schemaName": c.schema.name(),
                "schema": c.schema.json_schema().to_string(),
                "schemaEncoding": "jsonschema",
            })
        })
        .collect();
    Message::text(json!({ "op": "advertise", "channels": list }).to_string())
}

/// One client connection.
async fn serve(stream: TcpStream, mut events: broadcast::Receiver<Event>, known: watch::Receiver<Vec<Channel>>) {
    let pick = |req: &Request, mut resp: Response| {
        let offered = req.headers().get("Sec-WebSocket-Protocol").and_then(|v| v.to_str().ok()).unwrap_or("");
        if offered.split(',').any(|p| p.trim() == SUBPROTOCOL) {
            resp.headers_mut().insert("Sec-WebSocket-Protocol", HeaderValue::from_static(SUBPROTOCOL));
        }
        Ok(resp)
    };
    let Ok(mut ws) = tokio_tungstenite::accept_hdr_async(stream, pick).await else { return };
    let info = json!({
        "op": "serverInfo",
        "name": "skein",
        "capabilities": [],
        "supportedEncodings": ["json"],
        "metadata": {},
        "sessionId": format!("skein-{}", std::process::id()),
    });
    let current = known.borrow().clone();
    if ws.send(Message::text(info.to_string())).await.is_err() || ws.send(advertise(&current)).await.is_err() {
        return;
    }
    let mut subs: HashMap<u32, u32> = HashMap::new(); // channel -> subscription id
    loop {
        tokio::select! {
            ev = events.recv() => match ev {
                Ok(Event::Advertise(ch)) => {
                    if ws.send(advertise(&[ch])).await.is_err() { return }
                }
                Ok(Event::Message { channel, t_ns, data }) => {
                    let Some(sub) = subs.get(&channel) else { continue };
                    let mut frame = Vec::with_capacity(13 + data.len());
                    frame.push(0x01);
                    frame.extend_from_slice(&sub.to_le_bytes());
                    frame.extend_from_slice(&t_ns.to_le_bytes());
                    frame.extend_from_slice(&data);
                    if ws.send(Message::binary(frame)).await.is_err() { return }
                }
                Err(broadcast::error::RecvError::Lagged(_)) => continue,
                Err(broadcast::error::RecvError::Closed) => return,
            },
            msg = ws.next() => match msg {
                Some(Ok(Message::Text(text))) => handle_request(&text, &mut subs),
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return,
                Some(Ok(_)) => {}
            },
        }
    }
}

/// Apply a client's `subscribe` / `unsubscribe`; anything else (or malformed) is ignored.
fn handle_request(text: &str, subs: &mut HashMap<u32, u32>) {
    let Ok(v) = serde_json::from_str::<Value>(text) else { return };
    match v["op"].as_str() {
        Some("subscribe") => {
            for s in v["subscriptions"].as_array().into_iter().flatten() {
                if let (Some(id), Some(ch)) = (s["id"].as_u64(), s["channelId"].as_u64()) {
                    subs.insert(ch as u32, id as u32);
                }
            }
        }
        Some("unsubscribe") => {
            let ids: Vec<u64> =
                v["subscriptionIds"].as_array().into_iter().flatten().filter_map(Value::as_u64).collect();
            subs.retain(|_, id| !ids.contains(&u64::from(*id)));
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_change_subscriptions_and_garbage_is_ignored() {
        let mut subs = HashMap::new();
        handle_request(
            r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":2},{"id":8,"channelId":3}]}"#,
            &mut subs,
        );
        assert_eq!(subs, HashMap::from([(2, 7), (3, 8)]));
        handle_request(r#"{"op":"unsubscribe","subscriptionIds":[7]}"#, &mut subs);
        assert_eq!(subs, HashMap::from([(3, 8)]));
        for junk in ["", "{", r#"{"op":"subscribe","subscriptions":"x"}"#, r#"{"op":"launch"}"#] {
            handle_request(junk, &mut subs);
        }
        assert_eq!(subs.len(), 1);
    }
}
