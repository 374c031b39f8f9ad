//! Parameter jobs: set a parameter by name through the TOC (write, then read back) or read
//! one, each reported as a [`Telemetry::Text`].

use super::{
    inflight::{InFlight, Key},
    status::severity,
};
use crate::{
    Telemetry,
    crtp::{ParamRequest, Toc, TocKind, Value, ValueType, encode_param_request},
};

/// What is to be done with one parameter.
#[derive(Debug, Clone, PartialEq)]
enum Stage {
    /// Write `Value`, then read it back.
    Write(Value),
    /// Read it (after a write: what it now holds).
    Read,
    /// Done.
    Done,
}

/// One parameter being set or read.
#[derive(Debug, Clone)]
struct Job {
    name: String,
    id: u16,
    ty: ValueType,
    stage: Stage,
    wanted: Option<Value>,
}

/// The parameter jobs of one client.
#[derive(Debug, Default)]
pub(super) struct ParamJobs {
    jobs: Vec<Job>,
}

/// Why a parameter cannot be set (the job is not made; `None`: the name is not in the table).
fn refuse(t_ns: u64, severity: u8, text: String, out: &mut Vec<Telemetry>) {
    out.push(Telemetry::Text { t_ns, severity, text });
}

impl ParamJobs {
    /// Set `name` to `value` (or only read it, `None`): queue the job's first request. Returns
    /// false if `name` is not in `toc` (the caller tells that, once for all names).
    pub(super) fn add(
        &mut self,
        t_ns: u64,
        toc: &Toc,
        name: &str,
        value: Option<f64>,
        inflight: &mut InFlight,
        out: &mut Vec<Telemetry>,
    ) -> bool {
        let Some(item) = toc.find(name) else { return false };
        let Some(ty) = item.value_type(TocKind::Param) else { return false };
        let wanted = match value.map(|v| Value::from_f64(ty, v)) {
            Some(Err(e)) => {
                let text = format!("param {name}: {} does not fit {} ({e}), not set", fmt(value), ty.c_name());
                refuse(t_ns, severity::ERROR, text, out);
                return true;
            }
            Some(Ok(_)) if item.read_only() => {
                refuse(t_ns, severity::WARNING, format!("param {name} is read-only, not set"), out);
                return true;
            }
            Some(Ok(v)) => Some(v),
            None => None,
        };
        self.jobs.retain(|j| j.id != item.id || j.stage == Stage::Done);
        let stage = wanted.map_or(Stage::Read, Stage::Write);
        let job = Job { name: name.to_string(), id: item.id, ty, stage, wanted };
        push(&job, inflight);
        self.jobs.push(job);
        true
    }

    /// Every job is done.
    pub(super) fn is_done(&self) -> bool {
        self.jobs.iter().all(|j| j.stage == Stage::Done)
    }

    /// A write was echoed (`value` as the firmware set it): read it back.
    pub(super) fn written(&mut self, id: u16, inflight: &mut InFlight) {
        if !inflight.answered(Key::ParamWrite(id)) {
            return;
        }
        if let Some(job) = self.jobs.iter_mut().find(|j| j.id == id && matches!(j.stage, Stage::Write(_))) {
            job.stage = Stage::Read;
            push(job, inflight);
        }
    }

    /// A read was answered: report it. Returns the parameter's name and value when read.
    pub(super) fn read(
        &mut self,
        t_ns: u64,
        id: u16,
        value: Result<&[u8], u8>,
        inflight: &mut InFlight,
        out: &mut Vec<Telemetry>,
    ) -> Option<(String, Value)> {
        if !inflight.answered(Key::ParamRead(id)) {
            return None;
        }
        let job = self.jobs.iter_mut().find(|j| j.id == id && j.stage == Stage::Read)?;
        job.stage = Stage::Done;
        let got = match value.map(|bytes| Value::from_bytes(job.ty, bytes)) {
            Ok(Ok(v)) => v,
            Ok(Err(e)) => {
                refuse(t_ns, severity::ERROR, format!("param {}: unreadable answer ({e})", job.name), out);
                return None;
            }
            Err(errno) => {
                refuse(t_ns, severity::ERROR, format!("param {}: read refused (errno {errno})", job.name), out);
                return None;
            }
        };
        let text = match job.wanted {
            Some(w) if w.same_bits(&got) => {
                (severity::INFO, format!("param {} = {} (set, read back)", job.name, fmt(Some(got.as_f64()))))
            }
            Some(w) => (
                severity::WARNING,
                format!(
                    "param {}: set to {} but reads back {}",
                    job.name,
                    fmt(Some(w.as_f64())),
                    fmt(Some(got.as_f64()))
                ),
            ),
            None => (severity::INFO, format!("param {} = {}", job.name, fmt(Some(got.as_f64())))),
        };
        refuse(t_ns, text.0, text.1, out);
        Some((job.name.clone(), got))
    }
}

/// The job's current request into `inflight`.
fn push(job: &Job, inflight: &mut InFlight) {
    let (key, req) = match &job.stage {
        Stage::Write(v) => (Key::ParamWrite(job.id), ParamRequest::Write { id: job.id, value: v.to_bytes() }),
        Stage::Read => (Key::ParamRead(job.id), ParamRequest::Read { id: job.id }),
        Stage::Done => return,
    };
    if let Ok(packet) = encode_param_request(&req) {
        inflight.push(key, packet);
    }
}

fn fmt(v: Option<f64>) -> String {
    v.map_or_else(|| "nothing".into(), |v| format!("{v}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::crtp::{PARAM_FLAG_READ_ONLY, TocItem};

    fn toc() -> Toc {
        let item =
            |id, type_code, group: &str, name: &str| TocItem { id, type_code, group: group.into(), name: name.into() };
        let items = vec![item(0, 0x08, "stabilizer", "estimator"), item(1, 0x06 | PARAM_FLAG_READ_ONLY, "deck", "ro")];
        Toc::new(TocKind::Param, 7, items).unwrap()
    }

    fn sent(f: &mut InFlight) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        f.transmit(0, &mut out);
        out
    }

    #[test]
    fn set_means_write_then_read_back() {
        let (mut jobs, mut f, mut out) = (ParamJobs::default(), InFlight::new(4, 1), Vec::new());
        assert!(jobs.add(0, &toc(), "stabilizer.estimator", Some(2.0), &mut f, &mut out));
        assert_eq!(sent(&mut f), vec![vec![0x2E, 0, 0, 2]]);
        jobs.written(0, &mut f);
        assert_eq!(sent(&mut f), vec![vec![0x2D, 0, 0]]);
        assert!(!jobs.is_done());
        let read = jobs.read(5, 0, Ok(&[2]), &mut f, &mut out);
        assert_eq!(read, Some(("stabilizer.estimator".into(), Value::U8(2))));
        assert!(jobs.is_done());
        assert!(matches!(&out[..], [Telemetry::Text { severity: 6, text, .. }] if text.contains("= 2")));
    }

    #[test]
    fn a_different_read_back_is_a_warning_and_bad_values_are_refused() {
        let (mut jobs, mut f, mut out) = (ParamJobs::default(), InFlight::new(4, 1), Vec::new());
        jobs.add(0, &toc(), "stabilizer.estimator", Some(2.0), &mut f, &mut out);
        sent(&mut f);
        jobs.written(0, &mut f);
        sent(&mut f);
        jobs.read(1, 0, Ok(&[1]), &mut f, &mut out);
        assert!(matches!(&out[..], [Telemetry::Text { severity: 4, .. }]));
        out.clear();
        assert!(jobs.add(0, &toc(), "stabilizer.estimator", Some(300.0), &mut f, &mut out));
        assert!(jobs.add(0, &toc(), "stabilizer.estimator", Some(1.5), &mut f, &mut out));
        assert!(jobs.add(0, &toc(), "deck.ro", Some(1.0), &mut f, &mut out));
        assert!(!jobs.add(0, &toc(), "no.such", Some(1.0), &mut f, &mut out));
        assert_eq!(out.len(), 3);
        assert!(f.is_idle(), "nothing sent for refused values");
        assert!(jobs.add(0, &toc(), "deck.ro", None, &mut f, &mut out), "reading a read-only one is fine");
        assert_eq!(sent(&mut f), vec![vec![0x2D, 1, 0]]);
        assert_eq!(jobs.read(0, 1, Err(2), &mut f, &mut out), None);
        assert!(matches!(out.last(), Some(Telemetry::Text { severity: 3, .. })));
    }
}
