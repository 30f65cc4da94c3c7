//! A Foxglove WebSocket client for the tests, written from the protocol
//! (`foxglove.sdk.v1`: JSON text messages `serverInfo`, `advertise`,
//! `subscribe`; binary message data: opcode 1, subscription id u32 LE,
//! log time u64 LE, the payload), not from the server's code.

use std::collections::BTreeMap;
use std::net::TcpStream;
use std::time::Duration;
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

/// An advertised channel.
#[derive(Debug, Clone)]
pub struct Advertised {
    /// Its id.
    pub id: u64,
    /// Its topic.
    pub topic: String,
    /// Its message encoding.
    pub encoding: String,
    /// Its schema's name.
    pub schema_name: String,
    /// Its schema's encoding.
    pub schema_encoding: String,
    /// Its schema.
    pub schema: String,
}

/// One message received.
#[derive(Debug, Clone)]
pub struct Received {
    /// The topic (from its subscription).
    pub topic: String,
    /// Its log time, Unix ns.
    pub log_time: u64,
    /// Its payload.
    pub data: Vec<u8>,
}

/// A connected client.
pub struct Client {
    ws: WebSocket<TcpStream>,
    /// The server's `serverInfo`.
    pub info: serde_json::Value,
    /// The channels advertised so far, by id.
    pub channels: BTreeMap<u64, Advertised>,
    subscriptions: BTreeMap<u32, String>,
}

impl Client {
    /// Connects to `url` (`ws://host:port`) and reads the server info.
    pub fn connect(url: &str) -> Result<Self, String> {
        let addr = url.trim_start_matches("ws://").to_string();
        let stream = TcpStream::connect(&addr).map_err(|e| format!("connecting {addr}: {e}"))?;
        stream
            .set_read_timeout(Some(Duration::from_secs(5)))
            .map_err(|e| e.to_string())?;
        let mut req = url.into_client_request().map_err(|e| e.to_string())?;
        req.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            "foxglove.sdk.v1".parse().expect("a header value"),
        );
        let (ws, resp) = tungstenite::client(req, stream).map_err(|e| e.to_string())?;
        let proto = resp
            .headers()
            .get("Sec-WebSocket-Protocol")
            .and_then(|v| v.to_str().ok())
            .unwrap_or_default()
            .to_string();
        if proto != "foxglove.sdk.v1" {
            return Err(format!("the server chose subprotocol `{proto}`"));
        }
        let mut c = Self {
            ws,
            info: serde_json::Value::Null,
            channels: BTreeMap::new(),
            subscriptions: BTreeMap::new(),
        };
        while c.info.is_null() {
            c.read_one()?;
        }
        Ok(c)
    }

    /// Reads messages until channels on every one of `topics` are
    /// advertised.
    pub fn await_channels(&mut self, topics: &[&str]) -> Result<(), String> {
        for _ in 0..1000 {
            if topics
                .iter()
                .all(|t| self.channels.values().any(|c| c.topic == *t))
            {
                return Ok(());
            }
            self.read_one()?;
        }
        Err(format!("not every one of {topics:?} was advertised"))
    }

    /// Subscribes to every advertised channel.
    pub fn subscribe_all(&mut self) -> Result<(), String> {
        let mut subs = Vec::new();
        for (i, (id, c)) in self.channels.iter().enumerate() {
            let sid = i as u32 + 1;
            self.subscriptions.insert(sid, c.topic.clone());
            subs.push(serde_json::json!({ "id": sid, "channelId": id }));
        }
        let msg = serde_json::json!({ "op": "subscribe", "subscriptions": subs });
        self.ws
            .send(Message::text(msg.to_string()))
            .map_err(|e| e.to_string())
    }

    /// Reads until one message data arrives, handling the protocol's other
    /// messages on the way; `Ok(None)` when the server closed.
    pub fn next_message(&mut self) -> Result<Option<Received>, String> {
        loop {
            match self.read_one() {
                Ok(Some(r)) => return Ok(Some(r)),
                Ok(None) => {}
                Err(e) if e.contains("closed") => return Ok(None),
                Err(e) => return Err(e),
            }
        }
    }

    /// Reads one WebSocket message.
    fn read_one(&mut self) -> Result<Option<Received>, String> {
        let m = self.ws.read().map_err(|e| match e {
            tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed => {
                "closed".to_string()
            }
            tungstenite::Error::Protocol(p) => format!("closed: {p}"),
            tungstenite::Error::Io(io) if io.kind() == std::io::ErrorKind::ConnectionReset => {
                "closed: reset".to_string()
            }
            e => e.to_string(),
        })?;
        match m {
            Message::Text(t) => {
                let v: serde_json::Value =
                    serde_json::from_str(&t).map_err(|e| format!("{e}: {t}"))?;
                match v["op"].as_str() {
                    Some("serverInfo") => self.info = v,
                    Some("advertise") => {
                        for c in v["channels"].as_array().into_iter().flatten() {
                            let s = |k: &str| c[k].as_str().unwrap_or_default().to_string();
                            let a = Advertised {
                                id: c["id"].as_u64().unwrap_or(u64::MAX),
                                topic: s("topic"),
                                encoding: s("encoding"),
                                schema_name: s("schemaName"),
                                schema_encoding: s("schemaEncoding"),
                                schema: s("schema"),
                            };
                            self.channels.insert(a.id, a);
                        }
                    }
                    _ => {}
                }
                Ok(None)
            }
            Message::Binary(b) => {
                if b.len() < 13 || b[0] != 1 {
                    return Ok(None);
                }
                let sid = u32::from_le_bytes(b[1..5].try_into().expect("4 bytes"));
                let log_time = u64::from_le_bytes(b[5..13].try_into().expect("8 bytes"));
                let topic = self
                    .subscriptions
                    .get(&sid)
                    .cloned()
                    .ok_or_else(|| format!("message data for unknown subscription {sid}"))?;
                Ok(Some(Received {
                    topic,
                    log_time,
                    data: b[13..].to_vec(),
                }))
            }
            Message::Close(_) => Err("closed".into()),
            _ => Ok(None),
        }
    }
}

/// What a client read of a run: per topic, the messages in arrival order.
pub fn read_for(c: &mut Client, d: Duration) -> Result<BTreeMap<String, Vec<Received>>, String> {
    let mut got: BTreeMap<String, Vec<Received>> = BTreeMap::new();
    // A bound on the test's wait, on the wall clock: nothing is asserted
    // on it.
    #[allow(clippy::disallowed_methods)]
    let until = std::time::Instant::now() + d;
    #[allow(clippy::disallowed_methods)]
    let before = || std::time::Instant::now() < until;
    while before() {
        match c.next_message()? {
            Some(r) => got.entry(r.topic.clone()).or_default().push(r),
            None => break,
        }
    }
    Ok(got)
}

/// The sequence numbers of JSON samples (their `header.seq`).
pub fn seqs(msgs: &[Received]) -> Vec<u64> {
    msgs.iter()
        .map(|m| {
            let v: serde_json::Value = serde_json::from_slice(&m.data).expect("a JSON sample");
            v["header"]["seq"].as_u64().expect("a sequence number")
        })
        .collect()
}
