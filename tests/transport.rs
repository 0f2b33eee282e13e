//! Transports on loopback: udpout both ways, and a TCP link that drops and
//! is re-established with backoff.

mod common;

use std::time::Duration;

use masc::link::frame::encode_v2;
use masc::link::transport::{Backoff, Link};
use masc::link::{ConnectionString, FrameDecoder, MavMessage};
use mavlink::dialects::ardupilotmega::MavAutopilot;
use mavlink::MavHeader;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, UdpSocket};

const AP: MavHeader = MavHeader {
    system_id: 1,
    component_id: 1,
    sequence: 0,
};

fn heartbeat_bytes() -> Vec<u8> {
    encode_v2(
        AP,
        &common::heartbeat(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA, 0, false),
    )
}

fn fast_backoff() -> Backoff {
    Backoff {
        min: Duration::from_millis(20),
        max: Duration::from_millis(200),
    }
}

async fn within<T>(what: &str, f: impl std::future::Future<Output = T>) -> T {
    tokio::time::timeout(Duration::from_secs(5), f)
        .await
        .unwrap_or_else(|_| panic!("timed out: {what}"))
}

#[tokio::test]
async fn udpout_sends_to_its_target_and_hears_the_reply() {
    let peer = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let port = peer.local_addr().unwrap().port();
    let conn: ConnectionString = format!("udpout:127.0.0.1:{port}").parse().unwrap();
    let mut link = Link::spawn(conn, fast_backoff());
    link.send(vec![0xAA, 0xBB]);
    let mut buf = [0u8; 512];
    let (n, from) = within("datagram at the peer", peer.recv_from(&mut buf))
        .await
        .unwrap();
    assert_eq!(&buf[..n], &[0xAA, 0xBB]);
    peer.send_to(&heartbeat_bytes(), from).await.unwrap();
    let frame = within("frame from the peer", link.frames.recv())
        .await
        .unwrap();
    assert!(matches!(frame.message, MavMessage::HEARTBEAT(_)));
}

#[tokio::test]
async fn tcpout_reconnects_after_the_server_drops_it() {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let conn: ConnectionString = format!("tcpout:127.0.0.1:{port}").parse().unwrap();
    let mut link = Link::spawn(conn, fast_backoff());

    // First connection: one frame, then the server hangs up.
    let (mut s1, _) = within("first accept", listener.accept()).await.unwrap();
    s1.write_all(&heartbeat_bytes()).await.unwrap();
    within("first frame", link.frames.recv()).await.unwrap();
    drop(s1);

    // The link comes back by itself, and traffic flows both ways again.
    let (mut s2, _) = within("second accept", listener.accept()).await.unwrap();
    s2.write_all(&heartbeat_bytes()).await.unwrap();
    within("frame after reconnect", link.frames.recv())
        .await
        .unwrap();
    link.send(heartbeat_bytes());
    let mut buf = vec![0u8; 64];
    let n = within("bytes at the server", s2.read(&mut buf))
        .await
        .unwrap();
    let mut d = FrameDecoder::new();
    d.push(&buf[..n]);
    assert!(d.next_frame().is_some());
    let stats = link.stats();
    assert_eq!(stats.connects, 2, "{stats:?}");
    assert_eq!(stats.disconnects, 1, "{stats:?}");
}

#[tokio::test]
async fn tcpout_keeps_trying_while_nobody_listens() {
    // Reserve a port, then free it so the first attempts are refused.
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let conn: ConnectionString = format!("tcpout:127.0.0.1:{port}").parse().unwrap();
    let mut link = Link::spawn(conn, fast_backoff());
    tokio::time::sleep(Duration::from_millis(150)).await;
    assert_eq!(link.stats().connects, 0);
    assert!(link.stats().last_error.is_some());
    let listener = TcpListener::bind(("127.0.0.1", port)).await.unwrap();
    let (mut s, _) = within("accept after refusals", listener.accept())
        .await
        .unwrap();
    s.write_all(&heartbeat_bytes()).await.unwrap();
    within("frame", link.frames.recv()).await.unwrap();
}

/// A pseudo-terminal pair: the link opens the slave as its serial device,
/// the test plays the autopilot on the master.
#[cfg(target_os = "linux")]
fn openpty() -> (std::fs::File, String) {
    use std::os::fd::FromRawFd;
    let (mut master, mut slave) = (0, 0);
    let mut name = [0 as libc::c_char; 128];
    // SAFETY: openpty writes two fds and a NUL-terminated name into buffers we own.
    let rc = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            name.as_mut_ptr(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    assert_eq!(rc, 0, "openpty");
    // SAFETY: `name` was NUL-terminated by openpty; the fds are ours to own.
    let path = unsafe { std::ffi::CStr::from_ptr(name.as_ptr()) }
        .to_string_lossy()
        .to_string();
    unsafe { libc::close(slave) };
    (unsafe { std::fs::File::from_raw_fd(master) }, path)
}

#[cfg(target_os = "linux")]
#[tokio::test]
async fn serial_link_reads_and_writes_frames() {
    use std::io::{Read, Write};
    let (mut master, path) = openpty();
    let conn: ConnectionString = format!("serial:{path}:57600").parse().unwrap();
    let mut link = Link::spawn(conn, fast_backoff());
    // Wait for the link to open the device before writing to it.
    within("serial open", async {
        while link.stats().connects == 0 {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await;
    master.write_all(&heartbeat_bytes()).unwrap();
    let frame = within("frame over serial", link.frames.recv())
        .await
        .unwrap();
    assert!(matches!(frame.message, MavMessage::HEARTBEAT(_)));
    link.send(heartbeat_bytes());
    let got = tokio::task::spawn_blocking(move || {
        let mut buf = [0u8; 64];
        let n = master.read(&mut buf).unwrap();
        buf[..n].to_vec()
    });
    let bytes = within("bytes at the master", got).await.unwrap();
    let mut d = FrameDecoder::new();
    d.push(&bytes);
    assert!(d.next_frame().is_some(), "{bytes:?}");
}
