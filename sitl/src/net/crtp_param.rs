//! A simulated Crazyflie's parameter subsystem behind CRTP port 2, as `param_task.c` and
//! `param_logic.c` run it, over the drone's parameters
//! ([`crate::crazyflie::tables::PARAMS`], stored and applied by [`CrazyflieSim::set_param`]):
//! the TOC; reads answered `[id][0][value]` or `[id][ENOENT]`; writes applied and sent back as
//! they came, `[id][PARAM_NOT_FOUND]` for an unknown id, nothing at all for a read-only
//! parameter (or, here, a value of the wrong size); extended types (v2: `[7][id][0][1]` for a
//! persistent parameter, `[7][id][ENOENT]` otherwise). Pure: packets in, packets out.

use skein_link::crtp::{
    PARAM_ENOENT, PARAM_EXTENDED_PERSISTENT, ParamRequest, ParamResponse, Value, decode_param_request,
    encode_param_response,
};

use crate::{
    CrazyflieSim,
    crazyflie::tables::{PARAMS, param_table},
};

/// `PARAM_NOT_FOUND`: the answer to a write of an unknown id.
const PARAM_NOT_FOUND: u8 = 2;

/// The firmware's answer to `request` (a port-2 packet), applying writes to `cf`.
pub fn answer(cf: &mut CrazyflieSim, request: &[u8]) -> Option<Vec<u8>> {
    let table = param_table();
    let resp = match decode_param_request(request).ok()? {
        ParamRequest::TocInfo => {
            ParamResponse::TocInfo { count: u16::try_from(table.items.len()).unwrap_or(u16::MAX), crc: table.crc }
        }
        ParamRequest::TocItem { id } => {
            table.items.get(usize::from(id)).cloned().map_or(ParamResponse::NoSuchItem, ParamResponse::TocItem)
        }
        ParamRequest::Read { id } => {
            ParamResponse::Read { id, value: cf.param(id).map(|v| v.to_bytes()).ok_or(PARAM_ENOENT) }
        }
        ParamRequest::Write { id, value } => {
            let Some(def) = PARAMS.get(usize::from(id)) else {
                return encode_param_response(&ParamResponse::Write { id, value: vec![PARAM_NOT_FOUND] }).ok();
            };
            let typed = Value::from_bytes(def.ty, &value).ok()?;
            cf.set_param(id, typed).ok()?;
            ParamResponse::Write { id, value }
        }
        ParamRequest::GetExtendedType { id } => {
            let persistent = PARAMS.get(usize::from(id)).is_some_and(|p| p.persistent);
            ParamResponse::ExtendedType {
                id,
                value: if persistent { Ok(PARAM_EXTENDED_PERSISTENT) } else { Err(PARAM_ENOENT) },
            }
        }
    };
    encode_param_response(&resp).ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_link::crtp::{decode_param_response, encode_param_request};
    use skein_types::Vec3;

    fn ask(cf: &mut CrazyflieSim, r: &ParamRequest) -> Option<ParamResponse> {
        answer(cf, &encode_param_request(r).unwrap()).map(|p| decode_param_response(&p).unwrap())
    }

    fn id(name: &str) -> u16 {
        u16::try_from(PARAMS.iter().position(|p| p.full_name() == name).unwrap()).unwrap()
    }

    #[test]
    fn reads_writes_and_refusals() {
        let mut cf = CrazyflieSim::hovering(Vec3::new(0.0, 0.0, 1.0), 0, 25.0).unwrap();
        let est = id("stabilizer.estimator");
        assert_eq!(
            ask(&mut cf, &ParamRequest::Read { id: est }),
            Some(ParamResponse::Read { id: est, value: Ok(vec![1]) })
        );
        let write = ParamRequest::Write { id: est, value: vec![2] };
        assert_eq!(ask(&mut cf, &write), Some(ParamResponse::Write { id: est, value: vec![2] }), "sent back");
        assert_eq!(cf.param_named("stabilizer.estimator"), Some(Value::U8(2)));
        let ro = id("firmware.modified");
        assert_eq!(ask(&mut cf, &ParamRequest::Write { id: ro, value: vec![1] }), None, "read-only: no answer");
        assert_eq!(ask(&mut cf, &ParamRequest::Write { id: est, value: vec![2, 0] }), None, "wrong size");
        assert_eq!(
            ask(&mut cf, &ParamRequest::Write { id: 500, value: vec![1] }),
            Some(ParamResponse::Write { id: 500, value: vec![PARAM_NOT_FOUND] })
        );
        assert_eq!(
            ask(&mut cf, &ParamRequest::Read { id: 500 }),
            Some(ParamResponse::Read { id: 500, value: Err(PARAM_ENOENT) })
        );
        let low = id("pm.lowVoltage");
        assert_eq!(
            ask(&mut cf, &ParamRequest::GetExtendedType { id: low }),
            Some(ParamResponse::ExtendedType { id: low, value: Ok(1) })
        );
        assert_eq!(
            ask(&mut cf, &ParamRequest::GetExtendedType { id: est }),
            Some(ParamResponse::ExtendedType { id: est, value: Err(PARAM_ENOENT) })
        );
        let Some(ParamResponse::TocInfo { count, .. }) = ask(&mut cf, &ParamRequest::TocInfo) else { panic!() };
        assert_eq!(usize::from(count), PARAMS.len());
        assert_eq!(ask(&mut cf, &ParamRequest::TocItem { id: count }), Some(ParamResponse::NoSuchItem));
        assert_eq!(answer(&mut cf, &[0x2F, 0]), None, "set-by-name is not served");
    }
}
