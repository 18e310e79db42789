//! The header every message carries: sequence number, capture time, and one (start, end) stamp per
//! paper component (Table I), filled in as the frame moves down the pipeline.

use iceoryx2::prelude::ZeroCopySend;

/// The computation components of the paper's Table I, in pipeline order.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Component {
    /// Image capture and stereo matching (camera or replay, then the stereo stage).
    Acquisition = 0,
    /// Plane removal and outlier rejection.
    Denoising = 1,
    /// Crop, Canny, features, grasp-point classifier, pair selection.
    PixelSelection = 2,
    /// Object class.
    Classification = 3,
    /// Hand orientation estimation.
    Orientation = 4,
    /// Nearest-neighbour look-ups (grasp database, planner seed).
    NearestNeighbour = 5,
    /// The handover optimisation.
    Optimization = 6,
}

/// Number of [`Component`]s, the length of [`Header::stamps`].
pub const COMPONENT_COUNT: usize = 7;

/// Host-to-host crossings a header records ([`Header::links`]): out to a second host and back.
pub const MAX_LINKS: usize = 2;

impl Component {
    /// All components in pipeline order.
    pub const ALL: [Component; COMPONENT_COUNT] = [
        Component::Acquisition,
        Component::Denoising,
        Component::PixelSelection,
        Component::Classification,
        Component::Orientation,
        Component::NearestNeighbour,
        Component::Optimization,
    ];

    /// The snake_case name used in config files and reports.
    pub fn name(self) -> &'static str {
        match self {
            Component::Acquisition => "acquisition",
            Component::Denoising => "denoising",
            Component::PixelSelection => "pixel_selection",
            Component::Classification => "classification",
            Component::Orientation => "orientation",
            Component::NearestNeighbour => "nearest_neighbour",
            Component::Optimization => "optimization",
        }
    }

    /// Parses the snake_case name.
    pub fn from_name(name: &str) -> Option<Component> {
        Component::ALL.into_iter().find(|c| c.name() == name)
    }

    /// The paper's measured time for this component (Table I), in milliseconds.
    pub fn paper_budget_ms(self) -> f64 {
        match self {
            Component::Acquisition => 40.0,
            Component::Denoising => 42.0,
            Component::PixelSelection => 130.0,
            Component::Classification => 80.0,
            Component::Orientation => 21.0,
            Component::NearestNeighbour => 16.0,
            Component::Optimization => 366.0,
        }
    }
}

/// A (start, end) pair of `CLOCK_MONOTONIC` nanoseconds; `start == 0` means "not stamped".
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("regrasp::Stamp")]
pub struct Stamp {
    /// Start, ns of `CLOCK_MONOTONIC` (0 = not stamped).
    pub start_ns: u64,
    /// End, ns of `CLOCK_MONOTONIC`.
    pub end_ns: u64,
}

impl Stamp {
    /// Whether the component was stamped.
    pub fn is_set(&self) -> bool {
        self.start_ns != 0
    }
    /// Duration in nanoseconds, 0 when unset or inverted.
    pub fn duration_ns(&self) -> u64 {
        self.end_ns.saturating_sub(self.start_ns)
    }
}

/// The common header at the start of every message's meta block.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("regrasp::Header")]
pub struct Header {
    /// Frame sequence number, set by the source (camera or replay) and kept by every stage.
    pub seq: u64,
    /// `CLOCK_MONOTONIC` ns at which the stereo pair was captured (or replayed).
    pub capture_ns: u64,
    /// Original capture time of a recorded frame, ns since the Unix epoch (0 for live frames).
    pub recorded_unix_ns: u64,
    /// One stamp per [`Component`], indexed by `Component as usize`.
    pub stamps: [Stamp; COMPONENT_COUNT],
    /// `CLOCK_MONOTONIC` ns at which the message carrying this header was published.
    pub publish_ns: u64,
    /// One stamp per crossing of the Zenoh bridge, in crossing order: from the sending bridge
    /// taking the message out of shared memory to the receiving bridge publishing it, both in
    /// the receiving host's clock (the bridge rebases every stamp of a message from another
    /// host). Unset slots have `start_ns == 0`; see [`Header::add_link`].
    pub links: [Stamp; MAX_LINKS],
}

impl Header {
    /// A header of frame `seq` captured at `capture_ns`, nothing stamped.
    pub fn new(seq: u64, capture_ns: u64) -> Self {
        Header {
            seq,
            capture_ns,
            ..Default::default()
        }
    }

    /// The stamp of `component`.
    pub fn stamp(&self, component: Component) -> Stamp {
        self.stamps[component as usize]
    }

    /// Records that `component` ran from `start_ns` to `end_ns`. A component that runs in two
    /// places (nearest neighbour: perception and planner) keeps the earliest start and latest end.
    pub fn set_stamp(&mut self, component: Component, start_ns: u64, end_ns: u64) {
        let s = &mut self.stamps[component as usize];
        if s.is_set() {
            s.start_ns = s.start_ns.min(start_ns);
            s.end_ns = s.end_ns.max(end_ns);
        } else {
            *s = Stamp { start_ns, end_ns };
        }
    }

    /// Records a crossing of the bridge in the first free slot of [`Header::links`]; when every
    /// slot is taken the last one is widened to cover this crossing too, so the total time spent
    /// on links is never lost.
    pub fn add_link(&mut self, start_ns: u64, end_ns: u64) {
        match self.links.iter_mut().find(|l| !l.is_set()) {
            Some(l) => *l = Stamp { start_ns, end_ns },
            None => {
                let l = &mut self.links[MAX_LINKS - 1];
                l.start_ns = l.start_ns.min(start_ns);
                l.end_ns = l.end_ns.max(end_ns);
            }
        }
    }

    /// The crossings recorded so far, in order.
    pub fn link_stamps(&self) -> impl Iterator<Item = Stamp> + '_ {
        self.links.iter().copied().filter(Stamp::is_set)
    }

    /// Nanoseconds from capture to the last end stamp (0 if nothing is stamped).
    pub fn latency_ns(&self) -> u64 {
        let last = self.stamps.iter().map(|s| s.end_ns).max().unwrap_or(0);
        last.saturating_sub(self.capture_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn component_names_round_trip() {
        for c in Component::ALL {
            assert_eq!(Component::from_name(c.name()), Some(c));
            assert_eq!(Component::ALL[c as usize], c);
        }
        assert_eq!(Component::from_name("nope"), None);
    }

    #[test]
    fn paper_total_is_695_ms() {
        let total: f64 = Component::ALL.iter().map(|c| c.paper_budget_ms()).sum();
        assert_eq!(total, 695.0);
    }

    #[test]
    fn stamps_merge_and_latency() {
        let mut h = Header::new(3, 1_000);
        h.set_stamp(Component::NearestNeighbour, 5_000, 6_000);
        h.set_stamp(Component::NearestNeighbour, 2_000, 9_000);
        assert_eq!(
            h.stamp(Component::NearestNeighbour),
            Stamp {
                start_ns: 2_000,
                end_ns: 9_000
            }
        );
        assert!(!h.stamp(Component::Denoising).is_set());
        assert_eq!(h.latency_ns(), 8_000);
    }

    #[test]
    fn links_fill_in_order_and_the_last_absorbs_the_rest() {
        let mut h = Header::new(1, 0);
        assert_eq!(h.link_stamps().count(), 0);
        h.add_link(10, 20);
        h.add_link(30, 40);
        h.add_link(50, 60);
        let l: Vec<_> = h.link_stamps().map(|s| (s.start_ns, s.end_ns)).collect();
        assert_eq!(l, vec![(10, 20), (30, 60)]);
    }
}
