//! Ports: a named listening socket registered with the name server, as YARP's `Port`.
//!
//! An [`InputPort`] receives: an output port connects to it with the tcp carrier and sends
//! data messages, each handed to the port's callback with its envelope. [`InputPort::subscribe`]
//! asks an output port (a board's `state:o`, a tracker's `data:o`) to connect to this one,
//! with the `/name` port command, as `yarp connect` does. An [`OutputPort`] is the other
//! side: it accepts the same port command and then writes each Bottle it is given to every
//! input port connected, so a stand-in device (the ball tracker of the test robot) works
//! with real YARP readers too.

use std::collections::HashMap;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::bottle::Value;
use crate::name::{NameError, NameServer};
use crate::wire::{self, Command, Envelope, Link, WireError};

/// What can go wrong with a port.
#[derive(Debug, thiserror::Error)]
pub enum PortError {
    /// The name server failed.
    #[error(transparent)]
    Name(#[from] NameError),
    /// A connection failed.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// A port that is not registered.
    #[error("no port {0} on the name server")]
    NotFound(String),
    /// The socket could not be opened.
    #[error("opening a socket: {0}")]
    Io(#[from] std::io::Error),
}

/// One data message received on an input port.
#[derive(Debug, Clone)]
pub struct Message {
    /// The sending port's name.
    pub from: String,
    /// Its envelope, if it sent one.
    pub envelope: Option<Envelope>,
    /// The payload (a Bottle, a Vector…).
    pub payload: Vec<u8>,
}

type Callback = dyn Fn(Message) + Send + Sync;

const EMPTY_BOTTLE: [u8; 8] = [0, 1, 0, 0, 0, 0, 0, 0];

struct Listener {
    name: String,
    ns: NameServer,
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    accept: Option<JoinHandle<()>>,
    peers: Arc<Mutex<Vec<TcpStream>>>,
}

impl Listener {
    fn open(
        ns: &NameServer,
        name: &str,
        serve: Arc<dyn Fn(TcpStream) + Send + Sync>,
    ) -> Result<Self, PortError> {
        let ip = ns.local_ip()?;
        let socket = TcpListener::bind(SocketAddr::new(ip, 0))?;
        let addr = socket.local_addr()?;
        ns.register(name, addr)?;
        let stop = Arc::new(AtomicBool::new(false));
        let peers: Arc<Mutex<Vec<TcpStream>>> = Arc::default();
        let (stop2, peers2) = (stop.clone(), peers.clone());
        let accept = std::thread::Builder::new()
            .name(format!("yarp {name}"))
            .spawn(move || {
                for conn in socket.incoming() {
                    if stop2.load(Ordering::Relaxed) {
                        break;
                    }
                    let Ok(conn) = conn else { continue };
                    if let Ok(c) = conn.try_clone() {
                        let mut p = peers2.lock().unwrap_or_else(|e| e.into_inner());
                        p.retain(|s| s.peer_addr().is_ok());
                        p.push(c);
                    }
                    let serve = serve.clone();
                    let _ = std::thread::Builder::new()
                        .name("yarp conn".into())
                        .spawn(move || serve(conn));
                }
            })?;
        Ok(Self {
            name: name.to_owned(),
            ns: ns.clone(),
            addr,
            stop,
            accept: Some(accept),
            peers,
        })
    }

    /// Registers the port again (after the name server restarted).
    fn reregister(&self) -> Result<bool, PortError> {
        match self.ns.query(&self.name)? {
            Some(c) if c.addr == self.addr => Ok(false),
            _ => {
                self.ns.register(&self.name, self.addr)?;
                Ok(true)
            }
        }
    }
}

impl Drop for Listener {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.ns.unregister(&self.name);
        for p in self.peers.lock().unwrap_or_else(|e| e.into_inner()).drain(..) {
            let _ = p.shutdown(std::net::Shutdown::Both);
        }
        // Wake the accept loop.
        let _ = TcpStream::connect_timeout(&self.addr, Duration::from_millis(200));
        if let Some(h) = self.accept.take() {
            let _ = h.join();
        }
    }
}

/// A port that receives.
pub struct InputPort {
    inner: Listener,
    senders: Senders,
}

/// Per sending port, how many of its connections are open.
type Senders = Arc<Mutex<HashMap<String, usize>>>;

/// Counts a sender's connection while it is open.
struct Live<'a>(&'a Senders, String);

impl Drop for Live<'_> {
    fn drop(&mut self) {
        let mut m = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(n) = m.get_mut(&self.1) {
            *n = n.saturating_sub(1);
            if *n == 0 {
                m.remove(&self.1);
            }
        }
    }
}

impl InputPort {
    /// Opens and registers `name`; `on_message` is called, on the connection's thread, for
    /// each data message.
    pub fn open(
        ns: &NameServer,
        name: &str,
        on_message: impl Fn(Message) + Send + Sync + 'static,
    ) -> Result<Self, PortError> {
        let cb: Arc<Callback> = Arc::new(on_message);
        let senders: Senders = Arc::default();
        let live = senders.clone();
        let serve = Arc::new(move |conn: TcpStream| {
            if let Err(e) = serve_input(conn, &*cb, &live) {
                tracing::debug!("input connection closed: {e}");
            }
        });
        Ok(Self {
            inner: Listener::open(ns, name, serve)?,
            senders,
        })
    }

    /// Its name.
    pub fn name(&self) -> &str {
        &self.inner.name
    }

    /// Asks the output port `output` to connect to this port.
    pub fn subscribe(&self, output: &str) -> Result<(), PortError> {
        let c = self
            .inner
            .ns
            .query(output)?
            .ok_or_else(|| PortError::NotFound(output.to_owned()))?;
        let mut link = Link::connect(c.addr, "external", false, Duration::from_secs(1))?;
        link.request_connection(&self.inner.name)?;
        Ok(())
    }

    /// Registers the port again if the name server lost it; `true` if it had.
    pub fn reregister(&self) -> Result<bool, PortError> {
        self.inner.reregister()
    }

    /// Whether the port `sender` has a connection to this port open.
    pub fn connected_from(&self, sender: &str) -> bool {
        self.senders
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .contains_key(sender)
    }
}

fn serve_input(mut conn: TcpStream, cb: &Callback, senders: &Senders) -> Result<(), WireError> {
    conn.set_nodelay(true)?;
    let (from, ack) = wire::accept_handshake(&mut conn)?;
    *senders
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .entry(from.clone())
        .or_default() += 1;
    let _live = Live(senders, from.clone());
    loop {
        let body = wire::read_message(&mut conn)?;
        let (cmd, payload) = Command::decode(&body)?;
        match cmd {
            Command::Data { reply, envelope } => {
                cb(Message {
                    from: from.clone(),
                    envelope,
                    payload: payload.to_vec(),
                });
                if reply {
                    std::io::Write::write_all(&mut conn, &EMPTY_BOTTLE)?;
                }
            }
            Command::Letter(b'q') => return Ok(()),
            Command::Text(t) if t == "q" => return Ok(()),
            _ => {}
        }
        if ack {
            wire::send_ack(&mut conn)?;
        }
    }
}

/// A port that sends to every input port connected to it.
pub struct OutputPort {
    inner: Listener,
    links: Arc<Mutex<Vec<(String, Link)>>>,
}

impl OutputPort {
    /// Opens and registers `name`.
    pub fn open(ns: &NameServer, name: &str) -> Result<Self, PortError> {
        let links: Arc<Mutex<Vec<(String, Link)>>> = Arc::default();
        let (ns2, me, links2) = (ns.clone(), name.to_owned(), links.clone());
        let serve = Arc::new(move |conn: TcpStream| {
            if let Err(e) = serve_output(conn, &ns2, &me, &links2) {
                tracing::debug!("command connection closed: {e}");
            }
        });
        Ok(Self {
            inner: Listener::open(ns, name, serve)?,
            links,
        })
    }

    /// Its name.
    pub fn name(&self) -> &str {
        &self.inner.name
    }

    /// Connects this port to the input port `input` (as `yarp connect` would).
    pub fn connect_to(&self, input: &str) -> Result<(), PortError> {
        connect_output(&self.inner.ns, &self.inner.name, input, &self.links)
    }

    /// How many input ports are connected.
    pub fn connections(&self) -> usize {
        self.links.lock().unwrap_or_else(|e| e.into_inner()).len()
    }

    /// Writes `items` to every connected input port, with `envelope`; connections that
    /// fail are dropped. Returns how many received it.
    pub fn write(&self, items: &[Value], envelope: Option<Envelope>) -> usize {
        let body = Value::encode(items);
        let mut links = self.links.lock().unwrap_or_else(|e| e.into_inner());
        links.retain_mut(|(name, l)| match l.post(&body, envelope) {
            Ok(()) => true,
            Err(e) => {
                tracing::info!(input = name.as_str(), "connection dropped: {e}");
                false
            }
        });
        links.len()
    }

    /// Registers the port again if the name server lost it.
    pub fn reregister(&self) -> Result<bool, PortError> {
        self.inner.reregister()
    }
}

fn connect_output(
    ns: &NameServer,
    me: &str,
    input: &str,
    links: &Mutex<Vec<(String, Link)>>,
) -> Result<(), PortError> {
    let c = ns
        .query(input)?
        .ok_or_else(|| PortError::NotFound(input.to_owned()))?;
    let link = Link::connect(c.addr, me, false, Duration::from_secs(1))?;
    let mut l = links.lock().unwrap_or_else(|e| e.into_inner());
    l.retain(|(n, _)| n != input);
    l.push((input.to_owned(), link));
    Ok(())
}

fn serve_output(
    mut conn: TcpStream,
    ns: &NameServer,
    me: &str,
    links: &Mutex<Vec<(String, Link)>>,
) -> Result<(), WireError> {
    let (_from, ack) = wire::accept_handshake(&mut conn)?;
    loop {
        let body = wire::read_message(&mut conn)?;
        let (cmd, _) = Command::decode(&body)?;
        match cmd {
            Command::Text(t) if t.starts_with('/') => {
                if let Err(e) = connect_output(ns, me, &t, links) {
                    tracing::warn!(input = t.as_str(), "cannot connect: {e}");
                }
            }
            Command::Data { reply: true, .. } => std::io::Write::write_all(&mut conn, &EMPTY_BOTTLE)?,
            Command::Letter(b'q') => return Ok(()),
            Command::Text(t) if t == "q" => return Ok(()),
            _ => {}
        }
        if ack {
            wire::send_ack(&mut conn)?;
        }
    }
}
