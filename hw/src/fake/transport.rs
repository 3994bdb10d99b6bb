//! The fake's transports: UDP (one socket, the last answer per client kept for retries) and
//! TCP (a thread per connection), each delivering an answer with its fault.

use std::collections::HashMap;
use std::io::{self, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::thread;
use std::time::Duration;

use super::state::{Answer, Shared, reply, target_of};
use super::{Fault, POLL};
use crate::bcap::client::{FrameError, read_frame};
use crate::bcap::{Hresult, Packet};

/// Bytes that are not a b-CAP packet (no SOH, nonsense length).
const GARBAGE: &[u8] = b"\x7fGARBAGE\xff\xff\xff\xff\x00\x13\x37";

/// Sends an answer through `send`; `false` if the peer is to be dropped (disconnect).
fn deliver(
    shared: &Shared,
    request: &Packet,
    answer: &Answer,
    mut send: impl FnMut(&[u8]) -> io::Result<()>,
) -> io::Result<bool> {
    match &answer.fault {
        Some(Fault::Drop) => return Ok(true),
        Some(Fault::Disconnect) => return Ok(false),
        Some(Fault::Garbage) => {
            send(GARBAGE)?;
            return Ok(true);
        }
        Some(Fault::Delay(d)) => sleep_unless_stopped(shared, *d),
        Some(Fault::Executing { count, interval }) => {
            let interim = reply(request, Hresult::S_EXECUTING, None).encode();
            for _ in 0..*count {
                if shared.stop.load(Ordering::SeqCst) {
                    return Ok(false);
                }
                send(&interim)?;
                thread::sleep(*interval);
            }
        }
        _ => {}
    }
    send(&answer.reply.encode())?;
    Ok(true)
}

fn sleep_unless_stopped(shared: &Shared, d: Duration) {
    let until = std::time::Instant::now() + d;
    while std::time::Instant::now() < until && !shared.stop.load(Ordering::SeqCst) {
        thread::sleep(POLL.min(until - std::time::Instant::now()));
    }
}

/// One UDP client's last answer, for retries (a DENSO server's dedup by `reserve`, docs/hardware.md).
struct UdpPeer {
    key: u16,
    target: String,
    reply: Packet,
    disconnected: bool,
}

pub(super) fn serve_udp(shared: &Shared, socket: &UdpSocket) {
    let mut peers: HashMap<SocketAddr, UdpPeer> = HashMap::new();
    let mut buf = vec![0u8; 64 * 1024];
    while !shared.stop.load(Ordering::SeqCst) {
        let (n, from) = match socket.recv_from(&mut buf) {
            Ok(x) => x,
            Err(_) => continue,
        };
        // Malformed requests get no answer, as a controller would drop them.
        let Ok(request) = Packet::decode(&buf[..n]) else {
            continue;
        };
        if peers.get(&from).is_some_and(|p| p.disconnected) {
            continue;
        }
        let key = if request.reserve == 0 {
            request.serial
        } else {
            request.reserve
        };
        let cached = peers
            .get(&from)
            .filter(|p| p.key == key && request.serial != key)
            .map(|p| (&p.reply, p.target.as_str()));
        let answer = shared.answer(&request, cached);
        let keep = deliver(shared, &request, &answer, |b| {
            socket.send_to(b, from).map(drop)
        })
        .unwrap_or(true);
        peers.insert(
            from,
            UdpPeer {
                key,
                target: target_of(&request),
                reply: answer.reply,
                disconnected: !keep,
            },
        );
    }
}

pub(super) fn serve_tcp(shared: &Arc<Shared>, listener: &TcpListener) {
    let mut connections = Vec::new();
    while !shared.stop.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((stream, _)) => {
                let s = shared.clone();
                if let Ok(t) = thread::Builder::new()
                    .name("fake-bcap-conn".into())
                    .spawn(move || serve_connection(&s, stream))
                {
                    connections.push(t);
                }
            }
            Err(_) => thread::sleep(POLL),
        }
    }
    for t in connections {
        let _ = t.join();
    }
}

fn serve_connection(shared: &Shared, mut stream: TcpStream) {
    if stream.set_nonblocking(false).is_err() || stream.set_read_timeout(Some(POLL)).is_err() {
        return;
    }
    let _ = stream.set_nodelay(true);
    let mut buf = Vec::new();
    while !shared.stop.load(Ordering::SeqCst) {
        let n = match read_frame(&mut stream, &mut buf) {
            Ok(Some(n)) => n,
            Err(FrameError::Timeout { partial: false }) => continue,
            // End of stream, a broken frame or a socket error: this connection is over.
            _ => return,
        };
        let Ok(request) = Packet::decode(&buf[..n]) else {
            return;
        };
        let answer = shared.answer(&request, None);
        let mut writer = &stream;
        match deliver(shared, &request, &answer, |b| writer.write_all(b)) {
            Ok(true) => {}
            _ => return,
        }
    }
}
