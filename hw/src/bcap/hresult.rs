//! HRESULTs and function IDs (docs/hardware.md, "The protocol as trepan speaks it").

use std::fmt;

/// A COM-style status: negative is failure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Hresult(pub i32);

// 0x8… codes do not fit i32 literals; the bit pattern is what travels.
const fn h(bits: u32) -> Hresult {
    Hresult(bits as i32)
}

impl Hresult {
    /// Success.
    pub const S_OK: Hresult = h(0);
    /// Success, with nothing done.
    pub const S_FALSE: Hresult = h(1);
    /// Interim reply: the call is still running.
    pub const S_EXECUTING: Hresult = h(0x0000_0900);
    /// The slave command buffer is full (success code).
    pub const S_BUF_FULL: Hresult = h(0x0F20_0501);
    /// Timed out.
    pub const E_TIMEOUT: Hresult = h(0x8000_0900);
    /// Not connected.
    pub const E_NOT_CONNECTED: Hresult = h(0x8000_0902);
    /// Too many objects on the connection.
    pub const E_MAX_OBJECT: Hresult = h(0x8000_0905);
    /// Already registered.
    pub const E_ALREADY_REGISTER: Hresult = h(0x8000_0906);
    /// A packet over the transport's limit.
    pub const E_TOO_MUCH_DATA: Hresult = h(0x8000_0909);
    /// Too many clients.
    pub const E_MAX_CONNECT: Hresult = h(0x8000_090B);
    /// Not implemented.
    pub const E_NOTIMPL: Hresult = h(0x8000_4001);
    /// Unspecified failure.
    pub const E_FAIL: Hresult = h(0x8000_4005);
    /// Bad handle.
    pub const E_HANDLE: Hresult = h(0x8007_0006);
    /// Bad argument.
    pub const E_INVALIDARG: Hresult = h(0x8007_0057);
    /// Unexpected.
    pub const E_UNEXPECTED: Hresult = h(0x8000_FFFF);
    /// Server busy: OSERR2HRESULT(170).
    pub const E_BUSY_PROC: Hresult = h(0x8007_00AA);
    /// The slave command buffer is full (the DENSO driver treats it as non-fatal).
    pub const E_BUF_FULL: Hresult = h(0x8320_1483);
    /// COBOTTA: a safety-related command without a prior `ManualResetPreparation`.
    pub const E_COBOTTA_SAFETY_STATE: Hresult = h(0x8350_0372);

    const NAMES: [(Hresult, &'static str); 19] = [
        (Self::S_OK, "S_OK"),
        (Self::S_FALSE, "S_FALSE"),
        (Self::S_EXECUTING, "S_EXECUTING"),
        (Self::S_BUF_FULL, "S_BUF_FULL"),
        (Self::E_TIMEOUT, "E_TIMEOUT"),
        (Self::E_NOT_CONNECTED, "E_NOT_CONNECTED"),
        (Self::E_MAX_OBJECT, "E_MAX_OBJECT"),
        (Self::E_ALREADY_REGISTER, "E_ALREADY_REGISTER"),
        (Self::E_TOO_MUCH_DATA, "E_TOO_MUCH_DATA"),
        (Self::E_MAX_CONNECT, "E_MAX_CONNECT"),
        (Self::E_NOTIMPL, "E_NOTIMPL"),
        (Self::E_FAIL, "E_FAIL"),
        (Self::E_HANDLE, "E_HANDLE"),
        (Self::E_INVALIDARG, "E_INVALIDARG"),
        (Self::E_UNEXPECTED, "E_UNEXPECTED"),
        (Self::E_BUSY_PROC, "E_BUSY_PROC"),
        (Self::E_BUF_FULL, "E_BUF_FULL"),
        (
            Self::E_COBOTTA_SAFETY_STATE,
            "COBOTTA: safety command without ManualResetPreparation",
        ),
        (h(0x8000_0901), "E_RECV_TIMEOUT"),
    ];

    /// Whether it reports a failure.
    pub fn is_failure(self) -> bool {
        self.0 < 0
    }

    /// The symbolic name, when it is one of the listed codes.
    pub fn name(self) -> Option<&'static str> {
        Self::NAMES
            .iter()
            .find(|(c, _)| *c == self)
            .map(|(_, n)| *n)
    }
}

impl fmt::Display for Hresult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.name() {
            Some(n) => write!(f, "{n} (0x{:08X})", self.0 as u32),
            None => write!(f, "HRESULT 0x{:08X}", self.0 as u32),
        }
    }
}

/// Function IDs of the calls trepan makes or serves.
pub mod func {
    /// ServiceStart(BSTR option).
    pub const SERVICE_START: i32 = 1;
    /// ServiceStop().
    pub const SERVICE_STOP: i32 = 2;
    /// Controller_Connect(name, provider, machine, option) → handle.
    pub const CONTROLLER_CONNECT: i32 = 3;
    /// Controller_Disconnect(handle).
    pub const CONTROLLER_DISCONNECT: i32 = 4;
    /// Controller_GetRobot(handle, name, option) → robot handle.
    pub const CONTROLLER_GET_ROBOT: i32 = 7;
    /// Controller_GetVariable(handle, name, option) → variable handle.
    pub const CONTROLLER_GET_VARIABLE: i32 = 9;
    /// Controller_Execute(handle, command, param) → VARIANT.
    pub const CONTROLLER_EXECUTE: i32 = 17;
    /// Robot_Execute(handle, command, param) → VARIANT.
    pub const ROBOT_EXECUTE: i32 = 64;
    /// Robot_Release(handle).
    pub const ROBOT_RELEASE: i32 = 84;
    /// Variable_GetValue(handle) → VARIANT.
    pub const VARIABLE_GET_VALUE: i32 = 101;
    /// Variable_Release(handle).
    pub const VARIABLE_RELEASE: i32 = 111;

    /// The name of a function ID, for messages.
    pub fn name(id: i32) -> &'static str {
        match id {
            SERVICE_START => "ServiceStart",
            SERVICE_STOP => "ServiceStop",
            CONTROLLER_CONNECT => "Controller_Connect",
            CONTROLLER_DISCONNECT => "Controller_Disconnect",
            CONTROLLER_GET_ROBOT => "Controller_GetRobot",
            CONTROLLER_GET_VARIABLE => "Controller_GetVariable",
            CONTROLLER_EXECUTE => "Controller_Execute",
            ROBOT_EXECUTE => "Robot_Execute",
            ROBOT_RELEASE => "Robot_Release",
            VARIABLE_GET_VALUE => "Variable_GetValue",
            VARIABLE_RELEASE => "Variable_Release",
            _ => "function",
        }
    }
}
