//! One mocap frame's poses for the drones on one dongle and channel, batched into packed
//! `EXT_POSE_PACKED` broadcasts ([`crtp::pack_poses`]: two bodies a packet).
//!
//! The station forwards a frame as one `send(t_ns, ExternalPose)` per drone, all with the same
//! `t_ns`. A frame closes when every drone on the channel has its pose, when a pose of another
//! frame arrives, or when the caller flushes it (the broadcaster does so a short while after the
//! frame's first pose, so an untracked drone does not hold the others back). Pure: no clock.

use skein_link::crtp::{self, CrtpMessage, PackedPose};

/// One packed broadcast and the tags of its bodies, in order (whose counters it charges).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PosePacket<T> {
    /// An [`CrtpMessage::ExtPosePacked`] with at most [`crtp::MAX_PACKED_POSES`] bodies.
    pub message: CrtpMessage,
    /// One tag per body.
    pub tags: Vec<T>,
}

/// The open frame: its time and the poses so far, one per drone id.
#[derive(Debug)]
pub(crate) struct FrameBatcher<T> {
    frame: Option<u64>,
    bodies: Vec<(PackedPose, T)>,
}

impl<T> Default for FrameBatcher<T> {
    fn default() -> Self {
        Self { frame: None, bodies: Vec::new() }
    }
}

impl<T> FrameBatcher<T> {
    /// The time of the open frame, if one is open.
    pub fn frame(&self) -> Option<u64> {
        self.frame
    }

    /// Add the pose of drone `pose.id` for the frame at `t_ns`, on a channel flown by `drones`
    /// drones. A pose of another frame first closes the open one; a second pose of the same drone
    /// in one frame replaces the first. Returns the packets of the frames this closed, in order.
    pub fn push(&mut self, t_ns: u64, pose: PackedPose, tag: T, drones: usize) -> Vec<PosePacket<T>> {
        let mut out = Vec::new();
        if self.frame.is_some_and(|open| open != t_ns) {
            out = self.flush();
        }
        self.frame = Some(t_ns);
        match self.bodies.iter_mut().find(|(p, _)| p.id == pose.id) {
            Some(slot) => *slot = (pose, tag),
            None => self.bodies.push((pose, tag)),
        }
        if self.bodies.len() >= drones {
            out.extend(self.flush());
        }
        out
    }

    /// Close the open frame: its packets (none if no frame is open).
    pub fn flush(&mut self) -> Vec<PosePacket<T>> {
        self.frame = None;
        let bodies = std::mem::take(&mut self.bodies);
        let poses: Vec<PackedPose> = bodies.iter().map(|(p, _)| *p).collect();
        let mut tags = bodies.into_iter().map(|(_, t)| t);
        crtp::pack_poses(&poses)
            .into_iter()
            .map(|message| {
                let n = match &message {
                    CrtpMessage::ExtPosePacked(b) => b.len(),
                    _ => 0,
                };
                PosePacket { message, tags: tags.by_ref().take(n).collect() }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_types::{UnitQuaternion, Vec3};

    fn pose(id: u8, x: f64) -> PackedPose {
        PackedPose { id, pos_world: Vec3::new(x, 0.5, 1.0), quat: UnitQuaternion::identity() }
    }

    fn ids(p: &PosePacket<&str>) -> Vec<u8> {
        match &p.message {
            CrtpMessage::ExtPosePacked(b) => b.iter().map(|b| b.id).collect(),
            other => panic!("not packed: {other:?}"),
        }
    }

    #[test]
    fn a_full_frame_goes_out_at_its_last_pose() {
        let mut b = FrameBatcher::default();
        assert!(b.push(10, pose(1, 0.0), "a", 3).is_empty());
        assert!(b.push(10, pose(2, 1.0), "b", 3).is_empty());
        assert_eq!(b.frame(), Some(10));
        let out = b.push(10, pose(3, 2.0), "c", 3);
        assert_eq!(out.len(), 2, "two bodies a packet");
        assert_eq!((ids(&out[0]), out[0].tags.clone()), (vec![1, 2], vec!["a", "b"]));
        assert_eq!((ids(&out[1]), out[1].tags.clone()), (vec![3], vec!["c"]));
        assert_eq!(b.frame(), None);
        assert!(b.flush().is_empty());
    }

    #[test]
    fn a_new_frame_closes_an_incomplete_one() {
        let mut b = FrameBatcher::default();
        assert!(b.push(10, pose(1, 0.0), "a", 3).is_empty());
        let out = b.push(20, pose(2, 0.0), "b", 3);
        assert_eq!(out.len(), 1);
        assert_eq!(ids(&out[0]), vec![1]);
        assert_eq!(b.frame(), Some(20));
        let out = b.flush();
        assert_eq!((ids(&out[0]), out[0].tags.clone()), (vec![2], vec!["b"]));
    }

    #[test]
    fn a_repeated_pose_replaces_the_first() {
        let mut b = FrameBatcher::default();
        assert!(b.push(10, pose(1, 0.0), "old", 2).is_empty());
        assert!(b.push(10, pose(1, 9.0), "new", 2).is_empty(), "still one drone short");
        let out = b.push(10, pose(2, 0.0), "b", 2);
        match &out[0].message {
            CrtpMessage::ExtPosePacked(bodies) => assert_eq!(bodies[0].pos_world.x, 9.0),
            other => panic!("not packed: {other:?}"),
        }
        assert_eq!(out[0].tags, vec!["new", "b"]);
    }

    #[test]
    fn packets_encode_and_decode_to_the_poses() {
        let mut b = FrameBatcher::default();
        let mut out = Vec::new();
        for id in 0..5 {
            out.extend(b.push(7, pose(id, f64::from(id) * 0.25), "t", 5));
        }
        assert_eq!(out.len(), 3);
        let mut seen = Vec::new();
        for p in &out {
            let packet = crtp::encode(&p.message).unwrap();
            assert!(packet.len() <= crtp::MAX_PACKET);
            match crtp::decode(&packet).unwrap() {
                CrtpMessage::ExtPosePacked(bodies) => {
                    assert_eq!(bodies.len(), p.tags.len());
                    seen.extend(bodies.iter().map(|b| (b.id, b.pos_world.x)));
                }
                other => panic!("not packed: {other:?}"),
            }
        }
        assert_eq!(seen, (0..5).map(|id| (id, f64::from(id) * 0.25)).collect::<Vec<_>>());
    }

    #[test]
    fn zero_drones_flushes_at_once() {
        let mut b = FrameBatcher::default();
        assert_eq!(b.push(1, pose(4, 0.0), (), 0).len(), 1);
        assert_eq!(b.frame(), None);
    }
}
