//! The faults the fake can inject, when they apply, and their command-line form
//! (`TARGET@N:FAULT[*COUNT]`).

use std::time::Duration;

use crate::bcap::Hresult;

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
