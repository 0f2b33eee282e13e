//! Transports: one task owns the socket or serial port, decodes frames into a
//! bounded channel and writes what it is given. TCP and serial links that drop
//! are re-established with exponential backoff; UDP never "drops".
//!
//! The task ends when the [`Link`] is dropped (its sender closes).

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::Serialize;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::sync::mpsc;

use super::conn::ConnectionString;
use super::frame::{Frame, FrameDecoder, FrameStats};

/// Frames waiting for the daemon. Under a flood the oldest work is not
/// queued without bound: new frames are dropped and counted.
const INBOUND_CAPACITY: usize = 1024;
const OUTBOUND_CAPACITY: usize = 256;
const READ_BUFFER_LEN: usize = 4096;

/// Link counters for logs and the snapshot.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LinkStats {
    pub decoder: FrameStats,
    pub bytes_in: u64,
    pub bytes_out: u64,
    pub frames_out: u64,
    /// Successful opens of the transport (1 for a link that never dropped).
    pub connects: u64,
    pub disconnects: u64,
    /// Frames dropped because the daemon fell behind.
    pub dropped_inbound: u64,
    /// Frames not sent: no peer yet (udpin before the first datagram), not
    /// connected, or a send error.
    pub unsent_outbound: u64,
    pub connected: bool,
    pub last_error: Option<String>,
}

/// Reconnection delays.
#[derive(Debug, Clone, Copy)]
pub struct Backoff {
    pub min: Duration,
    pub max: Duration,
}

/// The daemon's end of a link.
#[derive(Debug)]
pub struct Link {
    pub frames: mpsc::Receiver<Frame>,
    pub outgoing: mpsc::Sender<Vec<u8>>,
    pub stats: Arc<Mutex<LinkStats>>,
    /// The autopilot's address once known (udpin): always sent to, whatever
    /// else is heard on the port, so a flood of other senders cannot push it
    /// out of the list of peers.
    pinned_peer: Arc<Mutex<Option<SocketAddr>>>,
}

impl Link {
    /// Starts the transport task for `conn`.
    pub fn spawn(conn: ConnectionString, backoff: Backoff) -> Link {
        Self::spawn_signed(conn, backoff, None)
    }

    /// [`Link::spawn`] verifying MAVLink 2 signatures on what arrives.
    pub fn spawn_signed(
        conn: ConnectionString,
        backoff: Backoff,
        signing: Option<Arc<super::signing::Signing>>,
    ) -> Link {
        let (frames_tx, frames) = mpsc::channel(INBOUND_CAPACITY);
        let (outgoing, out_rx) = mpsc::channel(OUTBOUND_CAPACITY);
        let stats = Arc::new(Mutex::new(LinkStats::default()));
        let pinned_peer = Arc::new(Mutex::new(None));
        tokio::spawn(run(
            conn,
            backoff,
            Pipes {
                frames_tx,
                out_rx,
                stats: Arc::clone(&stats),
                pinned_peer: Arc::clone(&pinned_peer),
            },
            signing,
        ));
        Link {
            frames,
            outgoing,
            stats,
            pinned_peer,
        }
    }

    /// A link made of channels (tests and in-process simulation).
    pub fn from_channels(frames: mpsc::Receiver<Frame>, outgoing: mpsc::Sender<Vec<u8>>) -> Link {
        Link {
            frames,
            outgoing,
            stats: Arc::new(Mutex::new(LinkStats::default())),
            pinned_peer: Arc::new(Mutex::new(None)),
        }
    }

    /// Tells a udpin link where the autopilot is (see `pinned_peer`).
    pub fn pin_peer(&self, addr: Option<SocketAddr>) {
        if let Ok(mut p) = self.pinned_peer.lock() {
            *p = addr;
        }
    }

    /// Queues bytes for sending; a full queue drops them (counted), never blocks.
    pub fn send(&self, bytes: Vec<u8>) {
        if self.outgoing.try_send(bytes).is_err() {
            with(&self.stats, |s| s.unsent_outbound += 1);
        }
    }

    pub fn stats(&self) -> LinkStats {
        self.stats.lock().map(|s| s.clone()).unwrap_or_default()
    }
}

/// Updates the shared counters; a poisoned lock (a panicked holder) only
/// costs the update.
fn with(stats: &Mutex<LinkStats>, f: impl FnOnce(&mut LinkStats)) {
    if let Ok(mut s) = stats.lock() {
        f(&mut s);
    }
}

enum Io {
    Udp {
        socket: UdpSocket,
        /// udpout: the one destination. udpin: none; replies go to every
        /// recent sender.
        peer: Option<SocketAddr>,
    },
    Tcp(TcpStream),
    Serial(tokio_serial::SerialStream),
}

/// Why a pump stopped.
enum Stop {
    /// The daemon dropped the link: end the task.
    Shutdown,
    /// The transport failed or closed: reconnect.
    Dropped(String),
}

async fn open(conn: &ConnectionString) -> std::io::Result<Io> {
    match conn {
        ConnectionString::UdpIn { .. } => {
            let socket = UdpSocket::bind(conn.socket_address().unwrap_or_default()).await?;
            Ok(Io::Udp { socket, peer: None })
        }
        ConnectionString::UdpOut { .. } => {
            let target = tokio::net::lookup_host(conn.socket_address().unwrap_or_default())
                .await?
                .next()
                .ok_or_else(|| {
                    std::io::Error::new(std::io::ErrorKind::NotFound, "host did not resolve")
                })?;
            let local: SocketAddr = if target.is_ipv4() {
                "0.0.0.0:0".parse().map_err(std::io::Error::other)?
            } else {
                "[::]:0".parse().map_err(std::io::Error::other)?
            };
            let socket = UdpSocket::bind(local).await?;
            // Connected: the kernel drops datagrams from any other address,
            // so nobody else on the network can speak for the autopilot.
            socket.connect(target).await?;
            Ok(Io::Udp {
                socket,
                peer: Some(target),
            })
        }
        ConnectionString::TcpOut { .. } => {
            let stream = TcpStream::connect(conn.socket_address().unwrap_or_default()).await?;
            stream.set_nodelay(true)?;
            Ok(Io::Tcp(stream))
        }
        ConnectionString::TcpIn { .. } => {
            let listener = TcpListener::bind(conn.socket_address().unwrap_or_default()).await?;
            let (stream, from) = listener.accept().await?;
            tracing::info!(%from, "TCP client connected");
            stream.set_nodelay(true)?;
            Ok(Io::Tcp(stream))
        }
        ConnectionString::Serial { path, baud } => {
            let port = tokio_serial::SerialStream::open(&tokio_serial::new(path, *baud))
                .map_err(std::io::Error::other)?;
            Ok(Io::Serial(port))
        }
    }
}

/// The link task's ends of the channels it shares with the daemon.
struct Pipes {
    frames_tx: mpsc::Sender<Frame>,
    out_rx: mpsc::Receiver<Vec<u8>>,
    stats: Arc<Mutex<LinkStats>>,
    pinned_peer: Arc<Mutex<Option<SocketAddr>>>,
}

async fn run(
    conn: ConnectionString,
    backoff: Backoff,
    mut pipes: Pipes,
    signing: Option<Arc<super::signing::Signing>>,
) {
    let stats = Arc::clone(&pipes.stats);
    let mut decoder = match signing {
        Some(s) => FrameDecoder::with_signing(s),
        None => FrameDecoder::new(),
    };
    let mut delay = backoff.min;
    loop {
        match open(&conn).await {
            Ok(io) => {
                delay = backoff.min;
                with(&stats, |s| {
                    s.connects += 1;
                    s.connected = true;
                });
                tracing::info!(link = %conn, "link open");
                let stop = match io {
                    Io::Udp { socket, peer } => {
                        pump_udp(socket, peer, &mut decoder, &mut pipes).await
                    }
                    Io::Tcp(stream) => pump_stream(stream, &mut decoder, &mut pipes).await,
                    Io::Serial(port) => pump_stream(port, &mut decoder, &mut pipes).await,
                };
                with(&stats, |s| s.connected = false);
                match stop {
                    Stop::Shutdown => return,
                    Stop::Dropped(why) => {
                        with(&stats, |s| {
                            s.disconnects += 1;
                            s.last_error = Some(why.clone());
                        });
                        tracing::warn!(link = %conn, reason = %why, "link dropped; reconnecting");
                    }
                }
            }
            Err(e) => {
                with(&stats, |s| s.last_error = Some(e.to_string()));
                tracing::warn!(link = %conn, error = %e, retry_in_s = delay.as_secs_f64(), "cannot open link");
            }
        }
        // Wait before retrying, discarding what the daemon sends meanwhile,
        // and end if the daemon goes away.
        let wait = tokio::time::sleep(delay);
        tokio::pin!(wait);
        loop {
            tokio::select! {
                () = &mut wait => break,
                msg = pipes.out_rx.recv() => match msg {
                    Some(_) => with(&stats, |s| s.unsent_outbound += 1),
                    None => return,
                },
            }
        }
        delay = (delay * 2).min(backoff.max);
    }
}

/// Hands decoded frames to the daemon; `false` when the daemon has gone.
fn deliver(
    decoder: &mut FrameDecoder,
    from: Option<SocketAddr>,
    frames_tx: &mpsc::Sender<Frame>,
    stats: &Mutex<LinkStats>,
) -> bool {
    let mut dropped = 0;
    let mut open = true;
    while let Some(mut frame) = decoder.next_frame() {
        frame.from = from;
        match frames_tx.try_send(frame) {
            Ok(()) => {}
            Err(mpsc::error::TrySendError::Full(_)) => dropped += 1,
            Err(mpsc::error::TrySendError::Closed(_)) => open = false,
        }
    }
    let decoded = decoder.stats();
    with(stats, |s| {
        s.decoder = decoded;
        s.dropped_inbound += dropped;
    });
    open
}

/// A udpin link answers every address heard from within this window, as
/// MAVProxy and mavlink-router do: the autopilot and a ground station may
/// share the port, and each needs our heartbeat.
const UDP_PEER_WINDOW: Duration = Duration::from_secs(5);
/// At most this many udpin peers are remembered (a flood of spoofed source
/// addresses cannot grow the list).
const UDP_MAX_PEERS: usize = 8;

async fn pump_udp(
    socket: UdpSocket,
    fixed_peer: Option<SocketAddr>,
    decoder: &mut FrameDecoder,
    pipes: &mut Pipes,
) -> Stop {
    let (frames_tx, stats) = (&pipes.frames_tx, &*pipes.stats);
    let mut buf = vec![0u8; 65_536];
    let mut heard: Vec<(SocketAddr, tokio::time::Instant)> = Vec::new();
    loop {
        tokio::select! {
            r = socket.recv_from(&mut buf) => match r {
                Ok((n, from)) => {
                    if fixed_peer.is_none() {
                        let now = tokio::time::Instant::now();
                        match heard.iter_mut().find(|(a, _)| *a == from) {
                            Some(entry) => entry.1 = now,
                            None => {
                                if heard.len() >= UDP_MAX_PEERS {
                                    // Forget the longest-silent one.
                                    if let Some(i) = heard.iter().enumerate().min_by_key(|(_, (_, t))| *t).map(|(i, _)| i) {
                                        heard.swap_remove(i);
                                    }
                                }
                                heard.push((from, now));
                            }
                        }
                    }
                    with(stats, |s| s.bytes_in += n as u64);
                    decoder.push(&buf[..n]);
                    let open = deliver(decoder, Some(from), frames_tx, stats);
                    decoder.end_of_datagram();
                    if !open {
                        return Stop::Shutdown;
                    }
                }
                // ICMP "port unreachable" from a peer that is not up yet
                // surfaces here on Linux: transient, keep the socket.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
                Err(e) => return Stop::Dropped(e.to_string()),
            },
            msg = pipes.out_rx.recv() => {
                let Some(bytes) = msg else { return Stop::Shutdown };
                let now = tokio::time::Instant::now();
                heard.retain(|(_, t)| now.saturating_duration_since(*t) <= UDP_PEER_WINDOW);
                let targets: Vec<SocketAddr> = match fixed_peer {
                    Some(p) => vec![p],
                    None => {
                        let pinned = pipes.pinned_peer.lock().ok().and_then(|p| *p);
                        let mut t: Vec<SocketAddr> = heard.iter().map(|(a, _)| *a).collect();
                        if let Some(p) = pinned.filter(|p| !t.contains(p)) {
                            t.push(p);
                        }
                        t
                    }
                };
                if targets.is_empty() {
                    with(stats, |s| s.unsent_outbound += 1);
                }
                for to in targets {
                    let sent = if fixed_peer.is_some() {
                        socket.send(&bytes).await
                    } else {
                        socket.send_to(&bytes, to).await
                    };
                    match sent {
                        Ok(n) => with(stats, |s| { s.bytes_out += n as u64; s.frames_out += 1; }),
                        Err(e) => with(stats, |s| { s.unsent_outbound += 1; s.last_error = Some(e.to_string()); }),
                    }
                }
            }
        }
    }
}

async fn pump_stream<S: AsyncRead + AsyncWrite + Unpin>(
    mut io: S,
    decoder: &mut FrameDecoder,
    pipes: &mut Pipes,
) -> Stop {
    let (frames_tx, stats) = (&pipes.frames_tx, &*pipes.stats);
    let mut buf = vec![0u8; READ_BUFFER_LEN];
    loop {
        tokio::select! {
            r = io.read(&mut buf) => match r {
                Ok(0) => return Stop::Dropped("closed by peer".into()),
                Ok(n) => {
                    with(stats, |s| s.bytes_in += n as u64);
                    decoder.push(&buf[..n]);
                    if !deliver(decoder, None, frames_tx, stats) {
                        return Stop::Shutdown;
                    }
                }
                Err(e) => return Stop::Dropped(e.to_string()),
            },
            msg = pipes.out_rx.recv() => match msg {
                None => return Stop::Shutdown,
                Some(bytes) => match io.write_all(&bytes).await {
                    Ok(()) => with(stats, |s| { s.bytes_out += bytes.len() as u64; s.frames_out += 1; }),
                    Err(e) => return Stop::Dropped(e.to_string()),
                },
            },
        }
    }
}
