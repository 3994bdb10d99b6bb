//! A fake DENSO b-CAP controller: a real server on TCP and UDP (one port) that speaks the
//! protocol as docs/hardware.md describes a controller doing it, keeps the joints of a
//! COBOTTA in slave mode, logs every call, and injects faults on request. Tests and dry runs
//! drive [`crate::cobotta`] against it.
//!
//! The rooms: the faults and their specification ([`fault`]), the protocol's state machine
//! (`state`) and the transports (`transport`); here, the server that joins them.

mod fault;
mod state;
mod transport;

use std::collections::{BTreeMap, HashMap};
use std::io;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpListener, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::{self, JoinHandle};
use std::time::Duration;

pub use fault::{Fault, FaultRule, FaultSpecError};
use state::{Shared, State};
use transport::{serve_tcp, serve_udp};

/// How often the server threads look at their stop flag.
const POLL: Duration = Duration::from_millis(20);

/// Where the fake listens and where its arm starts.
#[derive(Debug, Clone, PartialEq)]
pub struct FakeConfig {
    /// Address to bind (loopback unless told otherwise).
    pub bind: IpAddr,
    /// Port for both TCP and UDP; 0 picks a free one.
    pub port: u16,
    /// Initial joints, degrees.
    pub q0_deg: [f64; 6],
    /// Joint limits, degrees: a target outside them is refused with `E_INVALIDARG`.
    pub lower_deg: [f64; 6],
    /// Upper joint limits, degrees.
    pub upper_deg: [f64; 6],
    /// The servo's first-order time constant, ms: the joints approach each `slvMove` target
    /// as 1 − e^(−t/τ) (0: at the target at once). Not a measured COBOTTA figure.
    pub servo_time_constant_ms: f64,
}

impl Default for FakeConfig {
    fn default() -> Self {
        // The COBOTTA's HOME_POSE and joint table (docs/hardware.md, "The arm").
        Self {
            bind: IpAddr::V4(Ipv4Addr::LOCALHOST),
            port: crate::bcap::DEFAULT_PORT,
            q0_deg: [0.0, 30.0, 100.0, 0.0, 50.0, 0.0],
            lower_deg: [-150.0, -60.0, 18.0, -170.0, -95.0, -170.0],
            upper_deg: [150.0, 100.0, 140.0, 170.0, 135.0, 170.0],
            servo_time_constant_ms: 0.0,
        }
    }
}

/// What the fake controller has seen and holds.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FakeStats {
    /// Calls executed, by target name (`"slvMove"`, `"ServiceStart"`, …).
    pub calls: BTreeMap<String, u64>,
    /// Every executed call's target, in order.
    pub sequence: Vec<String>,
    /// Faults applied.
    pub faults_applied: u64,
    /// Joints now, degrees.
    pub q_deg: [f64; 6],
    /// Slave mode now (0: normal).
    pub mode: i32,
    /// Motor power now.
    pub motor_on: bool,
    /// Whether a client holds the arm.
    pub arm_taken: bool,
    /// The `WDT=` of the last ServiceStart, ms.
    pub watchdog_ms: Option<u64>,
    /// The last `ExtSpeed` (speed, accel, decel percent).
    pub ext_speed: Option<[f32; 3]>,
    /// The largest change of any joint from one `slvMove` target to the next, degrees (a
    /// target that jumps after the loop fell behind shows here).
    pub max_step_deg: f64,
    /// Times the watchdog (`ServiceStart` `WDT=`) expired in slave mode: the arm stopped and
    /// slave mode ended (the motor stays on; `slvMove` is refused until it is entered again).
    pub watchdog_stops: u64,
    /// The last `slvMove` target, degrees (the joints approach it through the servo's lag).
    pub target_deg: [f64; 6],
}

impl FakeStats {
    /// Executed calls of `target`.
    pub fn count(&self, target: &str) -> u64 {
        self.calls.get(target).copied().unwrap_or(0)
    }
}

/// The running fake; dropping it stops its threads.
pub struct FakeController {
    addr: SocketAddr,
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
}

impl FakeController {
    /// Binds TCP and UDP on one port and starts serving.
    pub fn start(config: FakeConfig) -> io::Result<Self> {
        let (tcp, udp) = bind_pair(config.bind, config.port)?;
        let addr = tcp.local_addr()?;
        let shared = Arc::new(Shared {
            state: Mutex::new(State {
                stats: FakeStats {
                    q_deg: config.q0_deg,
                    target_deg: config.q0_deg,
                    ..FakeStats::default()
                },
                servo_tau_s: config.servo_time_constant_ms * 1e-3,
                servo_at: std::time::Instant::now(),
                last_request: None,
                lower: config.lower_deg,
                upper: config.upper_deg,
                next_handle: 1,
                controllers: Vec::new(),
                robots: Vec::new(),
                variables: HashMap::new(),
                faults: Vec::new(),
            }),
            stop: AtomicBool::new(false),
        });
        udp.set_read_timeout(Some(POLL))?;
        tcp.set_nonblocking(true)?;
        let s = shared.clone();
        let udp_thread = thread::Builder::new()
            .name("fake-bcap-udp".into())
            .spawn(move || serve_udp(&s, &udp))?;
        let s = shared.clone();
        let tcp_thread = thread::Builder::new()
            .name("fake-bcap-tcp".into())
            .spawn(move || serve_tcp(&s, &tcp))?;
        Ok(Self {
            addr,
            shared,
            threads: vec![udp_thread, tcp_thread],
        })
    }

    /// The address it serves on (TCP and UDP).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Adds a fault rule.
    pub fn inject(&self, rule: FaultRule) {
        self.shared.lock().faults.push(rule);
    }

    /// What it has seen so far.
    pub fn stats(&self) -> FakeStats {
        self.shared.lock().stats.clone()
    }

    /// Stops serving and joins its threads.
    pub fn stop(mut self) -> FakeStats {
        self.halt();
        self.stats()
    }

    fn halt(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for FakeController {
    fn drop(&mut self) {
        self.halt();
    }
}

fn bind_pair(ip: IpAddr, port: u16) -> io::Result<(TcpListener, UdpSocket)> {
    if port != 0 {
        return Ok((TcpListener::bind((ip, port))?, UdpSocket::bind((ip, port))?));
    }
    // A free port for both: take TCP's, retry if UDP's is taken.
    let mut last = None;
    for _ in 0..16 {
        let tcp = TcpListener::bind((ip, 0))?;
        let port = tcp.local_addr()?.port();
        match UdpSocket::bind((ip, port)) {
            Ok(udp) => return Ok((tcp, udp)),
            Err(e) => last = Some(e),
        }
    }
    Err(last.expect("tried at least once"))
}
