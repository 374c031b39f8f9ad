//! The live view speaks Foxglove's WebSocket protocol: a client connects with the
//! `foxglove.websocket.v1` subprotocol, sees the channels advertised, subscribes, and gets
//! the flight's messages as binary frames while the (real-time) flight runs.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::{net::SocketAddr, time::Duration};

use futures_util::{SinkExt, StreamExt};
use serde_json::Value;
use skein_e2e::circle_config;
use skein_station::{SimOptions, run_sim_with};
use tokio_tungstenite::tungstenite::{Message, client::IntoClientRequest, http::HeaderValue};

fn free_port() -> SocketAddr {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap()
}

#[test]
fn a_foxglove_client_sees_the_flight_live() {
    let addr = free_port();
    let cfg = circle_config(2, 0.5, "[mission]\nmax_time_s = 6.0\n");
    let flight = std::thread::spawn(move || {
        run_sim_with(&cfg, 1, &SimOptions { live: Some(addr), threads: Some(1), ..SimOptions::default() }).unwrap()
    });
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(async {
        let mut req = format!("ws://{addr}").into_client_request().unwrap();
        req.headers_mut().insert("Sec-WebSocket-Protocol", HeaderValue::from_static("foxglove.websocket.v1"));
        let give_up = tokio::time::Instant::now() + Duration::from_secs(10);
        let mut ws = loop {
            match tokio_tungstenite::connect_async(req.clone()).await {
                Ok((ws, resp)) => {
                    assert_eq!(resp.headers()["Sec-WebSocket-Protocol"], "foxglove.websocket.v1");
                    break ws;
                }
                Err(e) if tokio::time::Instant::now() > give_up => panic!("no live server at {addr}: {e}"),
                Err(_) => tokio::time::sleep(Duration::from_millis(50)).await,
            }
        };
        let first: Value = match ws.next().await.unwrap().unwrap() {
            Message::Text(t) => serde_json::from_str(&t).unwrap(),
            other => panic!("expected serverInfo, got {other:?}"),
        };
        assert_eq!(first["op"], "serverInfo");
        let mut tf_channel = None;
        let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
        while tokio::time::Instant::now() < deadline {
            let msg = tokio::time::timeout(Duration::from_secs(5), ws.next()).await.unwrap().unwrap().unwrap();
            match msg {
                Message::Text(t) => {
                    let v: Value = serde_json::from_str(&t).unwrap();
                    for ch in v["channels"].as_array().into_iter().flatten() {
                        if ch["topic"] == "/tf" && tf_channel.is_none() {
                            assert_eq!(ch["schemaName"], "foxglove.FrameTransform");
                            assert_eq!(ch["encoding"], "json");
                            tf_channel = ch["id"].as_u64();
                            let sub = format!(
                                r#"{{"op":"subscribe","subscriptions":[{{"id":42,"channelId":{}}}]}}"#,
                                ch["id"]
                            );
                            ws.send(Message::text(sub)).await.unwrap();
                        }
                    }
                }
                Message::Binary(b) => {
                    assert!(tf_channel.is_some(), "data before subscribing");
                    assert_eq!(b[0], 0x01);
                    assert_eq!(u32::from_le_bytes(b[1..5].try_into().unwrap()), 42);
                    let t_ns = u64::from_le_bytes(b[5..13].try_into().unwrap());
                    let tf: Value = serde_json::from_slice(&b[13..]).unwrap();
                    assert_eq!(tf["parent_frame_id"], "world");
                    assert!(tf["child_frame_id"] == "cf0" || tf["child_frame_id"] == "cf1", "{tf}");
                    assert!(t_ns > 0);
                    return;
                }
                _ => {}
            }
        }
        panic!("no /tf message within 5 s");
    });
    let out = flight.join().unwrap();
    assert!(out.summary.wall_time_s >= 2.0, "--live must pace the flight in real time: {:?}", out.summary);
}
