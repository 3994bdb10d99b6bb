//! A fake DENSO b-CAP controller: a real server on TCP and UDP (one port) that speaks the
//! protocol as `../shared/reference/specimen-and-hardware.md` §2 describes a controller doing
//! it, keeps the joints of a COBOTTA in slave mode, logs every call, and injects faults on
//! request. Tests and dry runs drive [`crate::cobotta`] against it.

use std::collections::{BTreeMap, HashMap};
use std::io::{self, Write};
use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::{self, JoinHandle};
use std::time::Duration;

use crate::bcap::client::{FrameError, read_frame};
use crate::bcap::{Array, Hresult, Packet, Variant, func};

/// How often the server threads look at their stop flag.
const POLL: Duration = Duration::from_millis(20);

/// One misbehaviour the fake can show.
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// The call runs, its reply comes this much later.
    Delay(Duration),
    /// The call runs, its reply is lost.
    Drop,
    /// Bytes that are not a b-CAP packet instead of the reply.
    Garbage,
    /// TCP: the connection is closed. UDP: the client is never answered again.
    Disconnect,
    /// `E_BUF_FULL` instead of running the call.
    BufFull,
    /// This failure status instead of running the call.
    Error(Hresult),
    /// `count` interim `S_EXECUTING` replies, `interval` apart, before the reply.
    Executing {
        /// How many.
        count: u32,
        /// Time between them.
        interval: Duration,
    },
}

/// When a fault applies: to calls of `target` from the `after`-th on (1-based), `count` times
/// (`None`: every time). `target` is a Robot_Execute command (`"slvMove"`) or a function name
/// (`"ServiceStart"`). A UDP retry answered from the cache counts as an application too.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultRule {
    /// Which calls.
    pub target: String,
    /// From the n-th such call.
    pub after: u64,
    /// How many times; `None` for always.
    pub count: Option<u64>,
    /// What happens.
    pub fault: Fault,
}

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
}

impl Default for FakeConfig {
    fn default() -> Self {
        // The COBOTTA's HOME_POSE and joint table (facts §1.1).
        Self {
            bind: IpAddr::V4(Ipv4Addr::LOCALHOST),
            port: crate::bcap::DEFAULT_PORT,
            q0_deg: [0.0, 30.0, 100.0, 0.0, 50.0, 0.0],
            lower_deg: [-150.0, -60.0, 18.0, -170.0, -95.0, -170.0],
            upper_deg: [150.0, 100.0, 140.0, 170.0, 135.0, 170.0],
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
}

impl FakeStats {
    /// Executed calls of `target`.
    pub fn count(&self, target: &str) -> u64 {
        self.calls.get(target).copied().unwrap_or(0)
    }
}

struct State {
    stats: FakeStats,
    lower: [f64; 6],
    upper: [f64; 6],
    next_handle: i32,
    controllers: Vec<i32>,
    robots: Vec<i32>,
    variables: HashMap<i32, String>,
    faults: Vec<FaultRule>,
}

struct Shared {
    state: Mutex<State>,
    stop: AtomicBool,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A panicking connection thread must not take the others down with it.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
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
                    ..FakeStats::default()
                },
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

/// What the transport does with a request.
struct Answer {
    reply: Packet,
    fault: Option<Fault>,
}

fn reply(request: &Packet, status: Hresult, value: Option<Variant>) -> Packet {
    Packet {
        serial: request.serial,
        reserve: 0,
        id: status.0,
        args: value.into_iter().collect(),
    }
}

/// The call's target name: the command of a Robot_Execute, else the function's name.
fn target_of(request: &Packet) -> String {
    if request.id == func::ROBOT_EXECUTE
        && let Some(command) = request.args.get(1).and_then(Variant::as_str)
    {
        return command.to_owned();
    }
    func::name(request.id).to_owned()
}

impl State {
    /// The fault for the `index`-th call of `target`, consuming one application.
    fn fault_for(&mut self, target: &str, index: u64) -> Option<Fault> {
        let rule = self
            .faults
            .iter_mut()
            .find(|r| r.target == target && index >= r.after && r.count.is_none_or(|c| c > 0))?;
        if let Some(c) = &mut rule.count {
            *c -= 1;
        }
        self.stats.faults_applied += 1;
        Some(rule.fault.clone())
    }

    fn handle_of(&self, v: Option<&Variant>, pool: &[i32]) -> Result<i32, Hresult> {
        v.and_then(Variant::as_i32)
            .filter(|h| pool.contains(h))
            .ok_or(Hresult::E_HANDLE)
    }

    fn new_handle(&mut self) -> i32 {
        let h = self.next_handle;
        self.next_handle += 1;
        h
    }

    /// Runs one call; `(status, value)`.
    fn execute(&mut self, request: &Packet) -> (Hresult, Option<Variant>) {
        match self.try_execute(request) {
            Ok(v) => (Hresult::S_OK, v),
            Err(status) => (status, None),
        }
    }

    fn try_execute(&mut self, request: &Packet) -> Result<Option<Variant>, Hresult> {
        let args = &request.args;
        let bstr = |i: usize| {
            args.get(i)
                .and_then(Variant::as_str)
                .ok_or(Hresult::E_INVALIDARG)
        };
        match request.id {
            func::SERVICE_START => {
                // ",WDT=400,InvokeTimeout=180000" (either may be left out).
                let option = args.first().and_then(Variant::as_str).unwrap_or("");
                for part in option.split(',') {
                    if let Some(ms) = part.trim().strip_prefix("WDT=") {
                        let ms: u64 = ms.parse().map_err(|_| Hresult::E_INVALIDARG)?;
                        if ms < 80 {
                            return Err(Hresult::E_INVALIDARG);
                        }
                        self.stats.watchdog_ms = Some(ms);
                    }
                }
                Ok(None)
            }
            func::SERVICE_STOP => Ok(None),
            func::CONTROLLER_CONNECT => {
                let provider = bstr(1)?;
                if !provider.eq_ignore_ascii_case("caoProv.DENSO.VRC")
                    && !provider.eq_ignore_ascii_case("caoProv.DENSO.VRC9")
                {
                    return Err(Hresult::E_INVALIDARG);
                }
                let h = self.new_handle();
                self.controllers.push(h);
                Ok(Some(Variant::I4(h)))
            }
            func::CONTROLLER_DISCONNECT => {
                let h = self.handle_of(args.first(), &self.controllers)?;
                self.controllers.retain(|&c| c != h);
                Ok(None)
            }
            func::CONTROLLER_GET_ROBOT => {
                self.handle_of(args.first(), &self.controllers)?;
                let h = self.new_handle();
                self.robots.push(h);
                Ok(Some(Variant::I4(h)))
            }
            func::CONTROLLER_GET_VARIABLE => {
                self.handle_of(args.first(), &self.controllers)?;
                let name = bstr(1)?.to_owned();
                let h = self.new_handle();
                self.variables.insert(h, name);
                Ok(Some(Variant::I4(h)))
            }
            func::VARIABLE_GET_VALUE => {
                let h = args
                    .first()
                    .and_then(Variant::as_i32)
                    .ok_or(Hresult::E_HANDLE)?;
                let name = self.variables.get(&h).ok_or(Hresult::E_HANDLE)?;
                Ok(Some(match name.to_ascii_uppercase().as_str() {
                    "@ERROR_CODE" => Variant::I4(0),
                    "@ERROR_DESCRIPTION" => Variant::Bstr(String::new()),
                    "@EMERGENCY_STOP" => Variant::Bool(false),
                    // 1 manual, 2 teach check, 3 auto.
                    "@MODE" => Variant::I4(3),
                    _ => return Err(Hresult::E_INVALIDARG),
                }))
            }
            func::VARIABLE_RELEASE => {
                let h = args
                    .first()
                    .and_then(Variant::as_i32)
                    .ok_or(Hresult::E_HANDLE)?;
                self.variables.remove(&h).ok_or(Hresult::E_HANDLE)?;
                Ok(None)
            }
            func::ROBOT_RELEASE => {
                let h = self.handle_of(args.first(), &self.robots)?;
                self.robots.retain(|&r| r != h);
                Ok(None)
            }
            func::ROBOT_EXECUTE => {
                self.handle_of(args.first(), &self.robots)?;
                let command = bstr(1)?.to_owned();
                self.robot_command(&command, args.get(2).unwrap_or(&Variant::Empty))
            }
            _ => Err(Hresult::E_NOTIMPL),
        }
    }

    fn joints(&self) -> Variant {
        let q = self.stats.q_deg;
        Variant::Array(Array::R8(vec![
            q[0], q[1], q[2], q[3], q[4], q[5], 0.0, 0.0,
        ]))
    }

    fn robot_command(
        &mut self,
        command: &str,
        param: &Variant,
    ) -> Result<Option<Variant>, Hresult> {
        let s = &mut self.stats;
        match command {
            "TakeArm" => s.arm_taken = true,
            "GiveArm" => {
                if s.mode != 0 {
                    return Err(Hresult::E_FAIL);
                }
                s.arm_taken = false;
            }
            "Motor" => {
                let on = match param {
                    Variant::Array(Array::I4(v)) if !v.is_empty() => v[0] != 0,
                    v => v.as_i32().ok_or(Hresult::E_INVALIDARG)? != 0,
                };
                if !s.arm_taken {
                    return Err(Hresult::E_FAIL);
                }
                if !on && s.mode != 0 {
                    return Err(Hresult::E_FAIL);
                }
                s.motor_on = on;
            }
            "ExtSpeed" => {
                let v = match param {
                    Variant::R4(x) => vec![*x],
                    Variant::Array(Array::R4(xs)) => xs.clone(),
                    other => other
                        .as_f64s()
                        .ok_or(Hresult::E_INVALIDARG)?
                        .into_iter()
                        .map(|x| x as f32)
                        .collect(),
                };
                let speed = *v.first().ok_or(Hresult::E_INVALIDARG)?;
                if !(0.0..=100.0).contains(&speed) {
                    return Err(Hresult::E_INVALIDARG);
                }
                let at = |i: usize| v.get(i).copied().unwrap_or(speed);
                s.ext_speed = Some([speed, at(1), at(2)]);
            }
            "slvChangeMode" => {
                let mode = param.as_i32().ok_or(Hresult::E_INVALIDARG)?;
                match mode {
                    0 => {}
                    0x102 | 0x202 => {
                        if !s.arm_taken || !s.motor_on {
                            return Err(Hresult::E_FAIL);
                        }
                    }
                    _ => return Err(Hresult::E_INVALIDARG),
                }
                s.mode = mode;
            }
            "slvMove" => {
                if s.mode & 0xFF != 2 {
                    return Err(Hresult::E_FAIL);
                }
                let target = param.as_f64s().ok_or(Hresult::E_INVALIDARG)?;
                if target.len() < 6 || target.iter().any(|x| !x.is_finite()) {
                    return Err(Hresult::E_INVALIDARG);
                }
                let inside = target
                    .iter()
                    .zip(self.lower.iter().zip(&self.upper))
                    .all(|(q, (lo, hi))| (lo..=hi).contains(&q));
                if !inside {
                    return Err(Hresult::E_INVALIDARG);
                }
                // An ideal servo: the joints are at the target by the next cycle.
                self.stats.q_deg.copy_from_slice(&target[..6]);
                return Ok(Some(self.joints()));
            }
            "CurJnt" | "HighCurJntEx" => return Ok(Some(self.joints())),
            "ClearError" | "slvSendFormat" | "slvRecvFormat" => {}
            _ => return Err(Hresult::E_NOTIMPL),
        }
        Ok(None)
    }
}

impl Shared {
    /// Runs a request (or finds it answered) and decides the fault, under one lock.
    fn answer(&self, request: &Packet, cached: Option<(&Packet, &str)>) -> Answer {
        let mut state = self.lock();
        if let Some((previous, target)) = cached {
            // A UDP retry of a call already run: the cached reply under the new serial.
            let index = state.stats.count(target);
            let fault = state.fault_for(target, index);
            return Answer {
                reply: Packet {
                    serial: request.serial,
                    ..previous.clone()
                },
                fault,
            };
        }
        let target = target_of(request);
        let index = {
            let n = state.stats.calls.entry(target.clone()).or_insert(0);
            *n += 1;
            *n
        };
        state.stats.sequence.push(target.clone());
        let fault = state.fault_for(&target, index);
        let reply = match &fault {
            Some(Fault::BufFull) => self::reply(request, Hresult::E_BUF_FULL, None),
            Some(Fault::Error(status)) => self::reply(request, *status, None),
            _ => {
                let (status, value) = state.execute(request);
                self::reply(request, status, value)
            }
        };
        Answer { reply, fault }
    }
}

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

/// One UDP client's last answer, for retries (the facts file's §2.5 dedup by `reserve`).
struct UdpPeer {
    key: u16,
    target: String,
    reply: Packet,
    disconnected: bool,
}

fn serve_udp(shared: &Shared, socket: &UdpSocket) {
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

fn serve_tcp(shared: &Arc<Shared>, listener: &TcpListener) {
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

/// Why a fault specification does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "fault {spec:?}: {why} (expected TARGET@N:FAULT[*COUNT], e.g. slvMove@100:drop, slvMove@50:delay=500, slvMove@10:error=0x80004005, slvMove@10:executing=50/20, slvMove@5:buf_full*3, slvMove@20:garbage, slvMove@20:disconnect)"
)]
pub struct FaultSpecError {
    spec: String,
    why: String,
}

impl std::str::FromStr for FaultRule {
    type Err = FaultSpecError;

    /// `TARGET@N:FAULT[*COUNT]`: from the N-th call of TARGET on, COUNT times (default:
    /// always). FAULT is `drop`, `garbage`, `disconnect`, `buf_full`, `delay=MS`,
    /// `error=HRESULT` (hex or decimal) or `executing=COUNT/INTERVAL_MS`.
    fn from_str(spec: &str) -> Result<Self, Self::Err> {
        let fail = |why: &str| FaultSpecError {
            spec: spec.to_owned(),
            why: why.to_owned(),
        };
        let (head, fault) = spec.split_once(':').ok_or_else(|| fail("no ':'"))?;
        let (target, after) = head.split_once('@').ok_or_else(|| fail("no '@N'"))?;
        if target.is_empty() {
            return Err(fail("empty target"));
        }
        let after: u64 = after.parse().map_err(|_| fail("N is not a whole number"))?;
        let (fault, count) = match fault.split_once('*') {
            Some((f, c)) => (
                f,
                Some(
                    c.parse::<u64>()
                        .map_err(|_| fail("COUNT is not a whole number"))?,
                ),
            ),
            None => (fault, None),
        };
        let ms = |s: &str| -> Result<Duration, FaultSpecError> {
            s.parse::<u64>()
                .map(Duration::from_millis)
                .map_err(|_| fail("milliseconds must be a whole number"))
        };
        let (name, value) = fault.split_once('=').unwrap_or((fault, ""));
        let fault = match (name, value) {
            ("drop", "") => Fault::Drop,
            ("garbage", "") => Fault::Garbage,
            ("disconnect", "") => Fault::Disconnect,
            ("buf_full", "") => Fault::BufFull,
            ("delay", v) => Fault::Delay(ms(v)?),
            ("error", v) => {
                let bits = match v.strip_prefix("0x").or_else(|| v.strip_prefix("0X")) {
                    Some(hex) => u32::from_str_radix(hex, 16).ok(),
                    None => v.parse::<i64>().ok().map(|x| x as u32),
                }
                .ok_or_else(|| fail("HRESULT must be hex (0x…) or decimal"))?;
                let status = Hresult(bits as i32);
                if !status.is_failure() {
                    return Err(fail("an error HRESULT has the top bit set"));
                }
                Fault::Error(status)
            }
            ("executing", v) => {
                let (n, interval) = v
                    .split_once('/')
                    .ok_or_else(|| fail("executing=COUNT/INTERVAL_MS"))?;
                Fault::Executing {
                    count: n.parse().map_err(|_| fail("COUNT is not a whole number"))?,
                    interval: ms(interval)?,
                }
            }
            _ => return Err(fail("unknown fault")),
        };
        Ok(FaultRule {
            target: target.to_owned(),
            after,
            count,
            fault,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_specs_parse() {
        let r: FaultRule = "slvMove@100:drop".parse().unwrap();
        assert_eq!(
            (r.target.as_str(), r.after, r.count, r.fault),
            ("slvMove", 100, None, Fault::Drop)
        );
        let r: FaultRule = "slvMove@5:buf_full*3".parse().unwrap();
        assert_eq!((r.count, r.fault), (Some(3), Fault::BufFull));
        let r: FaultRule = "slvMove@1:error=0x80004005".parse().unwrap();
        assert_eq!(r.fault, Fault::Error(Hresult::E_FAIL));
        let r: FaultRule = "ServiceStart@1:executing=5/20".parse().unwrap();
        assert_eq!(
            r.fault,
            Fault::Executing {
                count: 5,
                interval: Duration::from_millis(20)
            }
        );
        for bad in [
            "slvMove",
            "slvMove:drop",
            "@1:drop",
            "slvMove@x:drop",
            "slvMove@1:melt",
            "slvMove@1:error=0x1",
            "slvMove@1:delay=fast",
        ] {
            let e = bad.parse::<FaultRule>().unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
    }
}
