//! The Net F/T client: biases the sensor, starts RDT streaming, and receives records on its
//! own thread into samples in platform time, checking their sequence and status.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use trepan_core::force::{ForceSample, ForceSource, Wrench};
use trepan_core::session::PlatformClock;

use super::codec::{Command, RdtError, Record, Request};

/// The client's settings (`[backend.real.force_sensor]`).
#[derive(Debug, Clone, PartialEq)]
pub struct NetFtConfig {
    /// The sensor's RDT address (port 49152).
    pub addr: SocketAddr,
    /// Counts per newton, from the sensor's calibration.
    pub counts_per_n: f64,
    /// Counts per newton metre, from the sensor's calibration.
    pub counts_per_n_m: f64,
    /// No record for this long is a stale stream.
    pub stale_after: Duration,
    /// At most this many records may be missing in one gap of the sequence.
    pub max_lost: u32,
}

/// Why the force stream failed. Every one is final: the run halts.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum NetFtError {
    /// The socket failed.
    #[error("Net F/T at {addr}: {message}")]
    Io {
        /// The sensor.
        addr: SocketAddr,
        /// The OS's message.
        message: String,
    },
    /// Nothing answers at the address (ICMP port unreachable).
    #[error("Net F/T at {0}: nothing answers (port unreachable)")]
    Disconnected(SocketAddr),
    /// No record for too long.
    #[error("Net F/T: no record for {silent_ms} ms (limit {limit_ms} ms)")]
    Stale {
        /// How long it has been silent.
        silent_ms: u64,
        /// The limit.
        limit_ms: u64,
    },
    /// Too many records missing at once.
    #[error("Net F/T: {missing} records lost between {after} and {next} (at most {limit})")]
    Lost {
        /// The last record taken.
        after: u32,
        /// The next one that came.
        next: u32,
        /// Records missing in between.
        missing: u32,
        /// The limit.
        limit: u32,
    },
    /// The sensor reports a fault in its status word.
    #[error("Net F/T status {status:#010x} in record {rdt_sequence}")]
    Status {
        /// The status word.
        status: u32,
        /// The record that carried it.
        rdt_sequence: u32,
    },
    /// A datagram that is not a record.
    #[error("Net F/T: {0}")]
    Malformed(RdtError),
}

/// What the receiver counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NetFtStats {
    /// Records taken.
    pub records: u64,
    /// Records missing from the sequence (within the limit).
    pub lost: u64,
    /// Records that came after a later one, or twice (dropped).
    pub out_of_order: u64,
}

#[derive(Debug, Default)]
struct Stream {
    samples: Vec<ForceSample>,
    error: Option<NetFtError>,
    stats: NetFtStats,
}

/// The client (see the module). Dropping it stops the stream and joins its thread.
pub struct NetFtClient {
    socket: Arc<UdpSocket>,
    stream: Arc<Mutex<Stream>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

fn lock(stream: &Mutex<Stream>) -> MutexGuard<'_, Stream> {
    stream.lock().unwrap_or_else(|e| e.into_inner())
}

/// The receiver wakes at least this often to check the stream's age and the stop flag.
const POLL: Duration = Duration::from_millis(10);

impl NetFtClient {
    /// Biases the sensor at its present load (the zero of every later record), starts
    /// streaming, and receives on a thread; samples are stamped by `clock`.
    pub fn connect(config: &NetFtConfig, clock: PlatformClock) -> Result<Self, NetFtError> {
        let addr = config.addr;
        let io = |e: std::io::Error| NetFtError::Io {
            addr,
            message: e.to_string(),
        };
        let local: SocketAddr = if addr.is_ipv4() {
            "0.0.0.0:0".parse().expect("an address")
        } else {
            "[::]:0".parse().expect("an address")
        };
        let socket = UdpSocket::bind(local).map_err(io)?;
        socket.connect(addr).map_err(io)?;
        socket.set_read_timeout(Some(POLL)).map_err(io)?;
        for command in [Command::SetBias, Command::StartStreaming] {
            let request = Request {
                command,
                sample_count: 0,
            };
            socket.send(&request.encode()).map_err(io)?;
        }
        let socket = Arc::new(socket);
        let stream = Arc::new(Mutex::new(Stream::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let receiver = Receiver {
            socket: Arc::clone(&socket),
            stream: Arc::clone(&stream),
            stop: Arc::clone(&stop),
            config: config.clone(),
            clock,
        };
        let thread = std::thread::Builder::new()
            .name("netft-rdt".into())
            .spawn(move || receiver.run())
            .map_err(io)?;
        Ok(Self {
            socket,
            stream,
            stop,
            thread: Some(thread),
        })
    }

    /// The samples since the last call, oldest first; the stream's failure once it failed.
    pub fn take(&mut self) -> Result<Vec<ForceSample>, NetFtError> {
        let mut s = lock(&self.stream);
        if let Some(e) = &s.error {
            return Err(e.clone());
        }
        Ok(std::mem::take(&mut s.samples))
    }

    /// What the receiver counted so far.
    pub fn stats(&self) -> NetFtStats {
        lock(&self.stream).stats
    }
}

impl ForceSource for NetFtClient {
    fn take(&mut self) -> Result<Vec<ForceSample>, Box<dyn std::error::Error + Send + Sync>> {
        NetFtClient::take(self).map_err(Into::into)
    }
}

impl Drop for NetFtClient {
    fn drop(&mut self) {
        let stop = Request {
            command: Command::Stop,
            sample_count: 0,
        };
        let _ = self.socket.send(&stop.encode());
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

struct Receiver {
    socket: Arc<UdpSocket>,
    stream: Arc<Mutex<Stream>>,
    stop: Arc<AtomicBool>,
    config: NetFtConfig,
    clock: PlatformClock,
}

impl Receiver {
    fn run(self) {
        let mut last: Option<u32> = None;
        let mut heard = Instant::now();
        let mut buf = [0u8; 64];
        while !self.stop.load(Ordering::SeqCst) {
            let outcome = match self.socket.recv(&mut buf) {
                Ok(n) => {
                    heard = Instant::now();
                    self.record(&buf[..n], &mut last)
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    let silent = heard.elapsed();
                    if silent > self.config.stale_after {
                        Err(NetFtError::Stale {
                            silent_ms: silent.as_millis() as u64,
                            limit_ms: self.config.stale_after.as_millis() as u64,
                        })
                    } else {
                        Ok(())
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {
                    Err(NetFtError::Disconnected(self.config.addr))
                }
                Err(e) => Err(NetFtError::Io {
                    addr: self.config.addr,
                    message: e.to_string(),
                }),
            };
            if let Err(e) = outcome {
                lock(&self.stream).error.get_or_insert(e);
                return;
            }
        }
    }

    /// Takes one datagram: checks it, its sequence and status, and keeps its sample.
    fn record(&self, bytes: &[u8], last: &mut Option<u32>) -> Result<(), NetFtError> {
        let record = Record::decode(bytes).map_err(NetFtError::Malformed)?;
        if record.status != 0 {
            return Err(NetFtError::Status {
                status: record.status,
                rdt_sequence: record.rdt_sequence,
            });
        }
        let mut s = lock(&self.stream);
        if let Some(prev) = *last {
            // Ahead by `gap` (wrapping): 1 is the next record; 0 or "behind" a repeat or a
            // late one, dropped.
            let gap = record.rdt_sequence.wrapping_sub(prev);
            if gap == 0 || gap > u32::MAX / 2 {
                s.stats.out_of_order += 1;
                return Ok(());
            }
            let missing = gap - 1;
            if missing > self.config.max_lost {
                return Err(NetFtError::Lost {
                    after: prev,
                    next: record.rdt_sequence,
                    missing,
                    limit: self.config.max_lost,
                });
            }
            s.stats.lost += u64::from(missing);
        }
        *last = Some(record.rdt_sequence);
        s.stats.records += 1;
        let c = record.counts.map(f64::from);
        let (f, t) = (self.config.counts_per_n, self.config.counts_per_n_m);
        s.samples.push(ForceSample {
            time_s: (self.clock)(),
            wrench: Wrench::new(
                Vector3::new(c[0] / f, c[1] / f, c[2] / f),
                Vector3::new(c[3] / t, c[4] / t, c[5] / t),
            ),
        });
        Ok(())
    }
}
