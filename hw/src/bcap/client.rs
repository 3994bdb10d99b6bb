//! A b-CAP client over UDP or TCP: serials, UDP retries with the reserve field, interim
//! `S_EXECUTING` replies, timeouts, and failure HRESULTs as typed errors.

use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::time::{Duration, Instant};

use super::CodecError;
use super::{Hresult, Packet, UDP_MAX_PACKET, Variant, frame_length, func, packet::LENGTH_PREFIX};

/// The transport.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    /// Datagrams; lost ones are retried (SmartArmStack drives the COBOTTA over UDP).
    Udp,
    /// A stream; no retries.
    Tcp,
}

/// Timeouts and retries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClientConfig {
    /// How long to wait for each reply (or for the next interim reply).
    pub timeout: Duration,
    /// UDP attempts per call, 1..=7 (TCP always makes one).
    pub retries: u32,
    /// How long a call may go on answering `S_EXECUTING` before the client gives up.
    pub invoke_timeout: Duration,
}

impl Default for ClientConfig {
    fn default() -> Self {
        // DENSO's bcap_service defaults: 3 s, 5 retries, invoke timeout 180 s.
        Self {
            timeout: Duration::from_secs(3),
            retries: 5,
            invoke_timeout: Duration::from_secs(180),
        }
    }
}

/// Why a call failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BcapError {
    /// The controller could not be reached.
    #[error("cannot connect to the b-CAP controller at {addr}")]
    Connect {
        /// Its address.
        addr: SocketAddr,
        /// Why.
        source: io::Error,
    },
    /// No reply in time.
    #[error("{call}: no reply within {timeout_ms} ms ({attempts} attempt(s))")]
    Timeout {
        /// The call.
        call: String,
        /// The per-reply timeout.
        timeout_ms: u64,
        /// Attempts made.
        attempts: u32,
    },
    /// Interim replies for longer than the invoke timeout.
    #[error("{call}: still executing (S_EXECUTING) after {waited_ms} ms")]
    StillExecuting {
        /// The call.
        call: String,
        /// How long it waited.
        waited_ms: u64,
    },
    /// The controller answered with a failure.
    #[error("{call}: the controller returned {hresult}")]
    Remote {
        /// The call.
        call: String,
        /// Its status.
        hresult: Hresult,
    },
    /// A reply that is not a b-CAP packet.
    #[error("{call}: malformed reply")]
    Malformed {
        /// The call.
        call: String,
        /// The defect.
        source: CodecError,
    },
    /// A reply of the wrong shape (a handle that is not an integer, say).
    #[error("{call}: unexpected reply: {what}")]
    Unexpected {
        /// The call.
        call: String,
        /// What was wrong.
        what: String,
    },
    /// The connection is gone.
    #[error("{call}: the controller closed the connection")]
    Disconnected {
        /// The call.
        call: String,
    },
    /// A request over the UDP packet limit.
    #[error("{call}: request of {len} bytes exceeds the UDP limit of {UDP_MAX_PACKET}")]
    TooMuchData {
        /// The call.
        call: String,
        /// Its length.
        len: usize,
    },
    /// The socket failed.
    #[error("{call}")]
    Io {
        /// The call.
        call: String,
        /// Why.
        source: io::Error,
    },
}

impl BcapError {
    /// The controller's status, when it answered with a failure.
    pub fn hresult(&self) -> Option<Hresult> {
        match self {
            BcapError::Remote { hresult, .. } => Some(*hresult),
            _ => None,
        }
    }
}

enum Transport {
    Udp(UdpSocket),
    Tcp(TcpStream),
}

/// One b-CAP connection. Calls are sequential: each waits for its reply.
pub struct Client {
    transport: Transport,
    peer: SocketAddr,
    config: ClientConfig,
    next_serial: u16,
    /// A TCP read stopped inside a packet: the stream can no longer be framed.
    broken: bool,
    buf: Vec<u8>,
}

fn is_timeout(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
    )
}

impl Client {
    /// Opens a connection (TCP connects; UDP binds an ephemeral port and fixes the peer).
    pub fn connect(
        peer: SocketAddr,
        protocol: Protocol,
        mut config: ClientConfig,
    ) -> Result<Self, BcapError> {
        let connect_err = |source| BcapError::Connect { addr: peer, source };
        config.retries = match protocol {
            Protocol::Tcp => 1,
            Protocol::Udp => config.retries.clamp(1, 7),
        };
        let transport = match protocol {
            Protocol::Udp => {
                let local: SocketAddr = if peer.is_ipv4() {
                    "0.0.0.0:0".parse().expect("literal")
                } else {
                    "[::]:0".parse().expect("literal")
                };
                let socket = UdpSocket::bind(local).map_err(connect_err)?;
                socket.connect(peer).map_err(connect_err)?;
                Transport::Udp(socket)
            }
            Protocol::Tcp => {
                let stream =
                    TcpStream::connect_timeout(&peer, config.timeout).map_err(connect_err)?;
                stream.set_nodelay(true).map_err(connect_err)?;
                Transport::Tcp(stream)
            }
        };
        Ok(Self {
            transport,
            peer,
            config,
            next_serial: 1,
            broken: false,
            buf: vec![0; 64 * 1024],
        })
    }

    /// The controller's address.
    pub fn peer(&self) -> SocketAddr {
        self.peer
    }

    /// The timeouts in force.
    pub fn config(&self) -> ClientConfig {
        self.config
    }

    /// Changes the timeouts (slave mode wants short ones).
    pub fn set_config(&mut self, config: ClientConfig) {
        let retries = match self.transport {
            Transport::Tcp(_) => 1,
            Transport::Udp(_) => config.retries.clamp(1, 7),
        };
        self.config = ClientConfig { retries, ..config };
    }

    fn serial(&mut self) -> u16 {
        let s = self.next_serial;
        // 1..=65535, never 0.
        self.next_serial = if s == u16::MAX { 1 } else { s + 1 };
        s
    }

    /// Calls `function` with `args`; returns the reply's value (argc 0 → `None`).
    /// `name` says what the call is in errors (`Robot_Execute(slvMove)`).
    pub fn call(
        &mut self,
        function: i32,
        name: &str,
        args: Vec<Variant>,
    ) -> Result<Option<Variant>, BcapError> {
        let call = || name.to_owned();
        if self.broken {
            return Err(BcapError::Disconnected { call: call() });
        }
        let started = Instant::now();
        let mut request = Packet {
            serial: 0,
            reserve: 0,
            id: function,
            args,
        };
        let attempts = self.config.retries;
        let mut sent = Vec::with_capacity(attempts as usize);
        for attempt in 0..attempts {
            request.serial = self.serial();
            if let Transport::Udp(_) = self.transport {
                // Every retry names the first attempt, so the server answers from its cache
                // instead of executing twice.
                request.reserve = *sent.first().unwrap_or(&request.serial);
            }
            sent.push(request.serial);
            let bytes = request.encode();
            match &mut self.transport {
                Transport::Udp(socket) => {
                    if bytes.len() > UDP_MAX_PACKET {
                        return Err(BcapError::TooMuchData {
                            call: call(),
                            len: bytes.len(),
                        });
                    }
                    socket.send(&bytes).map_err(|source| BcapError::Io {
                        call: call(),
                        source,
                    })?;
                }
                Transport::Tcp(stream) => {
                    if let Err(source) = stream.write_all(&bytes) {
                        self.broken = true;
                        return Err(match source.kind() {
                            io::ErrorKind::BrokenPipe
                            | io::ErrorKind::ConnectionReset
                            | io::ErrorKind::ConnectionAborted => {
                                BcapError::Disconnected { call: call() }
                            }
                            _ => BcapError::Io {
                                call: call(),
                                source,
                            },
                        });
                    }
                }
            }
            match self.await_reply(&sent, started, name)? {
                Some(reply) => {
                    let status = Hresult(reply.id);
                    if status.is_failure() {
                        return Err(BcapError::Remote {
                            call: call(),
                            hresult: status,
                        });
                    }
                    return Ok(reply.args.into_iter().next());
                }
                None if attempt + 1 < attempts => continue,
                None => break,
            }
        }
        Err(BcapError::Timeout {
            call: call(),
            timeout_ms: self.config.timeout.as_millis() as u64,
            attempts,
        })
    }

    /// Waits for the final reply to any of `serials`; `None` when one timeout passes with
    /// nothing (the caller may retry). Interim `S_EXECUTING` replies restart the wait, up to
    /// the invoke timeout.
    fn await_reply(
        &mut self,
        serials: &[u16],
        started: Instant,
        name: &str,
    ) -> Result<Option<Packet>, BcapError> {
        let call = || name.to_owned();
        let mut deadline = Instant::now() + self.config.timeout;
        loop {
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            let wait = deadline - now;
            let packet = match &mut self.transport {
                Transport::Udp(socket) => {
                    socket
                        .set_read_timeout(Some(wait))
                        .map_err(|source| BcapError::Io {
                            call: call(),
                            source,
                        })?;
                    let n = match socket.recv(&mut self.buf) {
                        Ok(n) => n,
                        Err(e) if is_timeout(&e) => return Ok(None),
                        // A port-unreachable answer to an earlier datagram: nobody listens.
                        Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {
                            return Err(BcapError::Disconnected { call: call() });
                        }
                        Err(source) => {
                            return Err(BcapError::Io {
                                call: call(),
                                source,
                            });
                        }
                    };
                    Packet::decode(&self.buf[..n]).map_err(|source| BcapError::Malformed {
                        call: call(),
                        source,
                    })?
                }
                Transport::Tcp(stream) => {
                    stream
                        .set_read_timeout(Some(wait))
                        .map_err(|source| BcapError::Io {
                            call: call(),
                            source,
                        })?;
                    match read_frame(stream, &mut self.buf) {
                        Ok(Some(n)) => Packet::decode(&self.buf[..n]).map_err(|source| {
                            self.broken = true;
                            BcapError::Malformed {
                                call: call(),
                                source,
                            }
                        })?,
                        Ok(None) => {
                            self.broken = true;
                            return Err(BcapError::Disconnected { call: call() });
                        }
                        Err(FrameError::Timeout { partial: false }) => return Ok(None),
                        Err(FrameError::Timeout { partial: true }) => {
                            self.broken = true;
                            return Ok(None);
                        }
                        Err(FrameError::Codec(source)) => {
                            self.broken = true;
                            return Err(BcapError::Malformed {
                                call: call(),
                                source,
                            });
                        }
                        Err(FrameError::Io(source)) => {
                            self.broken = true;
                            return Err(match source.kind() {
                                io::ErrorKind::ConnectionReset
                                | io::ErrorKind::ConnectionAborted => {
                                    BcapError::Disconnected { call: call() }
                                }
                                _ => BcapError::Io {
                                    call: call(),
                                    source,
                                },
                            });
                        }
                    }
                }
            };
            if !serials.contains(&packet.serial) {
                // A late answer to an earlier call: already given up on, drop it.
                continue;
            }
            if Hresult(packet.id) == Hresult::S_EXECUTING {
                let waited = started.elapsed();
                if waited >= self.config.invoke_timeout {
                    return Err(BcapError::StillExecuting {
                        call: call(),
                        waited_ms: waited.as_millis() as u64,
                    });
                }
                deadline = Instant::now() + self.config.timeout;
                continue;
            }
            return Ok(Some(packet));
        }
    }

    /// `ServiceStart(option)`, e.g. `",WDT=400,InvokeTimeout=180000"`.
    pub fn service_start(&mut self, option: &str) -> Result<(), BcapError> {
        self.call(func::SERVICE_START, "ServiceStart", vec![option.into()])
            .map(drop)
    }

    /// `ServiceStop()`.
    pub fn service_stop(&mut self) -> Result<(), BcapError> {
        self.call(func::SERVICE_STOP, "ServiceStop", vec![])
            .map(drop)
    }

    /// `Controller_Connect(name, provider, machine, option)` → controller handle.
    pub fn controller_connect(
        &mut self,
        name: &str,
        provider: &str,
        machine: &str,
        option: &str,
    ) -> Result<i32, BcapError> {
        let reply = self.call(
            func::CONTROLLER_CONNECT,
            "Controller_Connect",
            vec![name.into(), provider.into(), machine.into(), option.into()],
        )?;
        handle(reply, "Controller_Connect")
    }

    /// `Controller_GetRobot(controller, name, option)` → robot handle.
    pub fn controller_get_robot(
        &mut self,
        controller: i32,
        name: &str,
        option: &str,
    ) -> Result<i32, BcapError> {
        let reply = self.call(
            func::CONTROLLER_GET_ROBOT,
            "Controller_GetRobot",
            vec![Variant::I4(controller), name.into(), option.into()],
        )?;
        handle(reply, "Controller_GetRobot")
    }

    /// `Controller_Disconnect(controller)`.
    pub fn controller_disconnect(&mut self, controller: i32) -> Result<(), BcapError> {
        self.call(
            func::CONTROLLER_DISCONNECT,
            "Controller_Disconnect",
            vec![Variant::I4(controller)],
        )
        .map(drop)
    }

    /// `Robot_Execute(robot, command, param)`.
    pub fn robot_execute(
        &mut self,
        robot: i32,
        command: &str,
        param: Variant,
    ) -> Result<Option<Variant>, BcapError> {
        self.call(
            func::ROBOT_EXECUTE,
            &format!("Robot_Execute({command})"),
            vec![Variant::I4(robot), command.into(), param],
        )
    }

    /// `Robot_Release(robot)`.
    pub fn robot_release(&mut self, robot: i32) -> Result<(), BcapError> {
        self.call(
            func::ROBOT_RELEASE,
            "Robot_Release",
            vec![Variant::I4(robot)],
        )
        .map(drop)
    }
}

fn handle(reply: Option<Variant>, call: &str) -> Result<i32, BcapError> {
    reply
        .as_ref()
        .and_then(Variant::as_i32)
        .ok_or_else(|| BcapError::Unexpected {
            call: call.to_owned(),
            what: format!("expected an integer handle, got {reply:?}"),
        })
}

/// Why a packet could not be read off a stream.
#[derive(Debug)]
pub(crate) enum FrameError {
    /// Nothing (or, with `partial`, part of a packet) arrived before the read timeout.
    Timeout {
        /// Some bytes of the packet were read.
        partial: bool,
    },
    /// The bytes are not a packet.
    Codec(CodecError),
    /// The socket failed.
    Io(io::Error),
}

/// Reads one length-framed packet into `buf` (grown as needed); `Ok(None)` on a clean end of
/// stream before the first byte.
pub(crate) fn read_frame(
    stream: &mut impl Read,
    buf: &mut Vec<u8>,
) -> Result<Option<usize>, FrameError> {
    let mut got = 0;
    let mut want = LENGTH_PREFIX;
    loop {
        if buf.len() < want {
            buf.resize(want, 0);
        }
        match stream.read(&mut buf[got..want]) {
            Ok(0) if got == 0 => return Ok(None),
            Ok(0) => {
                return Err(FrameError::Io(io::Error::new(
                    io::ErrorKind::UnexpectedEof,
                    "connection closed inside a packet",
                )));
            }
            Ok(n) => got += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) if is_timeout(&e) => return Err(FrameError::Timeout { partial: got > 0 }),
            Err(e) => return Err(FrameError::Io(e)),
        }
        if got == LENGTH_PREFIX && want == LENGTH_PREFIX {
            want = frame_length(&buf[..LENGTH_PREFIX]).map_err(FrameError::Codec)?;
        }
        if got == want && want > LENGTH_PREFIX {
            return Ok(Some(want));
        }
    }
}
