//! The fake controller's side of the protocol: its state (handles, joints, slave mode,
//! motor, variables, the log of calls), what each call does to it, and which fault a call
//! meets.

use std::collections::HashMap;
use std::sync::atomic::AtomicBool;
use std::sync::{Mutex, MutexGuard};
use std::time::Instant;

use super::{FakeStats, Fault, FaultRule};
use crate::bcap::{Array, Hresult, Packet, Variant, func};

pub(super) struct State {
    pub(super) stats: FakeStats,
    pub(super) lower: [f64; 6],
    pub(super) upper: [f64; 6],
    pub(super) next_handle: i32,
    pub(super) controllers: Vec<i32>,
    pub(super) robots: Vec<i32>,
    pub(super) variables: HashMap<i32, String>,
    pub(super) faults: Vec<FaultRule>,
    /// The servo's time constant, seconds (0: ideal).
    pub(super) servo_tau_s: f64,
    /// When the joints were last brought up to date.
    pub(super) servo_at: Instant,
    /// When the last request came (the watchdog's reference).
    pub(super) last_request: Option<Instant>,
}

pub(super) struct Shared {
    pub(super) state: Mutex<State>,
    pub(super) stop: AtomicBool,
}

impl Shared {
    pub(super) fn lock(&self) -> MutexGuard<'_, State> {
        // A panicking connection thread must not take the others down with it.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// What the transport does with a request.
pub(super) struct Answer {
    pub(super) reply: Packet,
    pub(super) fault: Option<Fault>,
}

pub(super) fn reply(request: &Packet, status: Hresult, value: Option<Variant>) -> Packet {
    Packet {
        serial: request.serial,
        reserve: 0,
        id: status.0,
        args: value.into_iter().collect(),
    }
}

/// The call's target name: the command of a Robot_Execute, else the function's name.
pub(super) fn target_of(request: &Packet) -> String {
    if request.id == func::ROBOT_EXECUTE
        && let Some(command) = request.args.get(1).and_then(Variant::as_str)
    {
        return command.to_owned();
    }
    func::name(request.id).to_owned()
}

impl State {
    /// Brings the joints up to `now` through the servo's first-order lag.
    fn advance_servo(&mut self, now: Instant) {
        let dt = now.saturating_duration_since(self.servo_at).as_secs_f64();
        self.servo_at = now;
        let s = &mut self.stats;
        let reach = if self.servo_tau_s > 0.0 {
            1.0 - (-dt / self.servo_tau_s).exp()
        } else {
            1.0
        };
        for (q, t) in s.q_deg.iter_mut().zip(&s.target_deg) {
            *q += (t - *q) * reach;
        }
    }

    /// A request at `now`: a watchdog that expired since the last one, in slave mode, has
    /// stopped the arm where it was and ended slave mode (the motor stays on).
    fn watch(&mut self, now: Instant) {
        if let (Some(wdt_ms), Some(last)) = (self.stats.watchdog_ms, self.last_request) {
            let expired_at = last + std::time::Duration::from_millis(wdt_ms);
            if self.stats.mode != 0 && now > expired_at {
                self.advance_servo(expired_at);
                self.stats.target_deg = self.stats.q_deg;
                self.stats.mode = 0;
                self.stats.watchdog_stops += 1;
            }
        }
        self.last_request = Some(now);
        self.advance_servo(now);
    }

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
                let step = target
                    .iter()
                    .zip(&self.stats.target_deg)
                    .map(|(t, q)| (t - q).abs())
                    .fold(0.0, f64::max);
                self.stats.max_step_deg = self.stats.max_step_deg.max(step);
                // The joints follow through the servo's lag (at once when ideal); the reply
                // is where they are now.
                self.stats.target_deg.copy_from_slice(&target[..6]);
                if self.servo_tau_s <= 0.0 {
                    self.stats.q_deg = self.stats.target_deg;
                }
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
    pub(super) fn answer(&self, request: &Packet, cached: Option<(&Packet, &str)>) -> Answer {
        let mut state = self.lock();
        // Any request, a retry too, shows the client alive.
        state.watch(Instant::now());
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
