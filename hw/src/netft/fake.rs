//! A fake Net F/T sensor on UDP: answers RDT requests (bias, start, stop) and streams records
//! of a settable load at a fixed rate, with faults on request (dropped, swapped and
//! duplicated records, a fault status, silence), for tests and `trepan fake-force-sensor`.

use std::net::{IpAddr, Ipv4Addr, SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use trepan_core::force::Wrench;

use super::codec::{Command, Record, Request};

/// Faults by record number (the RDT sequence, from 1); 0 or `None`: never.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FakeNetFtFaults {
    /// Every k-th record is not sent.
    pub drop_every: u32,
    /// Every k-th record is sent after the next one.
    pub swap_every: u32,
    /// Every k-th record is sent twice.
    pub duplicate_every: u32,
    /// From this record on, the status word reports a fault.
    pub bad_status_from: Option<u32>,
    /// After this record nothing more is sent (a dead sensor or cable).
    pub silent_after: Option<u32>,
}

/// The fake's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct FakeNetFtConfig {
    /// Address to bind.
    pub bind: IpAddr,
    /// Port (0: any free one; the sensor's is 49152).
    pub port: u16,
    /// Records per second.
    pub rate_hz: f64,
    /// Counts per newton.
    pub counts_per_n: f64,
    /// Counts per newton metre.
    pub counts_per_n_m: f64,
    /// The faults.
    pub faults: FakeNetFtFaults,
}

impl Default for FakeNetFtConfig {
    fn default() -> Self {
        Self {
            bind: IpAddr::V4(Ipv4Addr::LOCALHOST),
            port: super::codec::RDT_PORT,
            rate_hz: 1000.0,
            counts_per_n: 1_000_000.0,
            counts_per_n_m: 1_000_000.0,
            faults: FakeNetFtFaults::default(),
        }
    }
}

/// What the fake saw and did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FakeNetFtStats {
    /// The requests received, in order.
    pub requests: Vec<Command>,
    /// Datagrams that were not requests.
    pub bad_requests: u64,
    /// Records sent (duplicates counted twice).
    pub sent: u64,
}

#[derive(Debug)]
struct State {
    load: Wrench,
    bias: [i64; 6],
    peer: Option<SocketAddr>,
    streaming: bool,
    next_rdt: u32,
    ft_sequence: u32,
    held: Option<Record>,
    stats: FakeNetFtStats,
}

/// The running fake; dropping it stops its thread.
pub struct FakeNetFt {
    addr: SocketAddr,
    state: Arc<Mutex<State>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

fn lock(state: &Mutex<State>) -> MutexGuard<'_, State> {
    state.lock().unwrap_or_else(|e| e.into_inner())
}

impl FakeNetFt {
    /// Binds and starts serving, with no load.
    pub fn start(config: FakeNetFtConfig) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(SocketAddr::new(config.bind, config.port))?;
        socket.set_read_timeout(Some(Duration::from_micros(500)))?;
        let addr = socket.local_addr()?;
        let state = Arc::new(Mutex::new(State {
            load: Wrench::default(),
            bias: [0; 6],
            peer: None,
            streaming: false,
            next_rdt: 1,
            ft_sequence: 0,
            held: None,
            stats: FakeNetFtStats::default(),
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let (thread_state, thread_stop) = (Arc::clone(&state), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name("fake-netft".into())
            .spawn(move || serve(&socket, &config, &thread_state, &thread_stop))?;
        Ok(Self {
            addr,
            state,
            stop,
            thread: Some(thread),
        })
    }

    /// Where it listens.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The load on the sensor from now on, newtons and newton metres.
    pub fn set_load(&self, load: Wrench) {
        lock(&self.state).load = load;
    }

    /// What it saw so far.
    pub fn stats(&self) -> FakeNetFtStats {
        lock(&self.state).stats.clone()
    }

    /// Stops serving and returns what it saw.
    pub fn stop(mut self) -> FakeNetFtStats {
        self.halt();
        self.stats()
    }

    fn halt(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for FakeNetFt {
    fn drop(&mut self) {
        self.halt();
    }
}

fn counts(load: &Wrench, config: &FakeNetFtConfig) -> [i64; 6] {
    let f = load
        .force_n
        .map(|x| (x * config.counts_per_n).round() as i64);
    let t = load
        .torque_n_m
        .map(|x| (x * config.counts_per_n_m).round() as i64);
    [f[0], f[1], f[2], t[0], t[1], t[2]]
}

fn serve(socket: &UdpSocket, config: &FakeNetFtConfig, state: &Mutex<State>, stop: &AtomicBool) {
    let period = Duration::from_secs_f64(1.0 / config.rate_hz);
    let mut next_due = Instant::now();
    let mut buf = [0u8; 64];
    while !stop.load(Ordering::SeqCst) {
        if let Ok((n, from)) = socket.recv_from(&mut buf) {
            let mut s = lock(state);
            match Request::decode(&buf[..n]) {
                Ok(request) => {
                    s.stats.requests.push(request.command);
                    match request.command {
                        Command::SetBias => s.bias = counts(&s.load, config),
                        Command::StartStreaming => {
                            s.peer = Some(from);
                            s.streaming = true;
                            s.next_rdt = 1;
                            next_due = Instant::now();
                        }
                        Command::Stop => s.streaming = false,
                    }
                }
                Err(_) => s.stats.bad_requests += 1,
            }
        }
        let mut s = lock(state);
        let Some(peer) = s.peer.filter(|_| s.streaming) else {
            continue;
        };
        let now = Instant::now();
        while next_due <= now {
            next_due += period;
            send_next(socket, peer, config, &mut s);
        }
    }
}

fn send_next(socket: &UdpSocket, peer: SocketAddr, config: &FakeNetFtConfig, s: &mut State) {
    let n = s.next_rdt;
    s.next_rdt = n.wrapping_add(1);
    s.ft_sequence = s.ft_sequence.wrapping_add(1);
    let f = &config.faults;
    if f.silent_after.is_some_and(|last| n > last) {
        return;
    }
    let every = |k: u32| k > 0 && n.is_multiple_of(k);
    let raw = counts(&s.load, config);
    let mut c = [0i32; 6];
    for k in 0..6 {
        c[k] = (raw[k] - s.bias[k]).clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
    }
    let record = Record {
        rdt_sequence: n,
        ft_sequence: s.ft_sequence,
        status: if f.bad_status_from.is_some_and(|from| n >= from) {
            0x8000_0001
        } else {
            0
        },
        counts: c,
    };
    if every(f.drop_every) {
        return;
    }
    if every(f.swap_every) && s.held.is_none() {
        s.held = Some(record);
        return;
    }
    let mut out = vec![record];
    if let Some(held) = s.held.take() {
        out.push(held);
    }
    if every(f.duplicate_every) {
        out.push(record);
    }
    for r in out {
        if socket.send_to(&r.encode(), peer).is_ok() {
            s.stats.sent += 1;
        }
    }
}
