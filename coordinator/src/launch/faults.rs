//! The coordinator's side of `--faults` (the language is in `uplan_agent::faults`).
//!
//! Message faults are the agents' business: the spec is handed to every agent, which
//! injects into its own sends. Process faults happen here, at the start of a tick and
//! before it is published: [`Schedule::actions`] says what to do to whom.
//!
//! The schedule also knows when faults are *active*, which the record needs:
//!
//! - a message fault is active in its tick window;
//! - `kill=A@T` from T until A is restarted (for ever if it never is);
//! - `stop=A@T1..T2` from T1 to T2;
//! - `restart=A@T` and `router-restart@T` are instants: they end at T.
//!
//! A *heal point* is a tick at which some fault has just ended and none is active; the
//! run must be coordinated again soon after each ([`recovery`]). [`Presence`] tracks
//! which agents an injected fault keeps from deciding, so that their silence is not
//! counted as a deadline miss while that lasts.

use uplan_agent::faults::{ProcessFault, Spec};

/// What to do at the start of a tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    Kill(usize),
    Restart(usize),
    Stop(usize),
    Cont(usize),
    RouterRestart,
}

pub struct Schedule {
    pub spec: Spec<usize>,
}

impl Schedule {
    /// The actions of tick `t`, in the order the spec names them; continuing a stopped
    /// agent comes first, so that `stop=A@2..4,kill=A@5` kills a running process.
    pub fn actions(&self, t: u64) -> Vec<Action> {
        let mut out = Vec::new();
        for p in &self.spec.processes {
            if let ProcessFault::Stop { agent, to, .. } = p {
                // A stop to u64::MAX is never continued (`to + 1` would wrap to 0).
                if to.checked_add(1) == Some(t) {
                    out.push(Action::Cont(*agent));
                }
            }
        }
        for p in &self.spec.processes {
            match *p {
                ProcessFault::Kill { agent, at } if at == t => out.push(Action::Kill(agent)),
                ProcessFault::Restart { agent, at } if at == t => out.push(Action::Restart(agent)),
                ProcessFault::Stop { agent, from, .. } if from == t => {
                    out.push(Action::Stop(agent))
                }
                ProcessFault::RouterRestart { at } if at == t => out.push(Action::RouterRestart),
                _ => {}
            }
        }
        out
    }

    /// The tick at which agent `a`, killed at `at`, is started again.
    fn restarted_after(&self, a: usize, at: u64) -> Option<u64> {
        self.spec
            .processes
            .iter()
            .filter_map(|p| match *p {
                ProcessFault::Restart { agent, at: r } if agent == a && r > at => Some(r),
                _ => None,
            })
            .min()
    }

    /// Is any fault active in tick `t` (see the module docs)? Instants count as active
    /// only at their own tick when `instants` is set.
    fn active(&self, t: u64, instants: bool) -> bool {
        self.spec.messages.iter().any(|m| m.ticks.contains(t))
            || self.spec.processes.iter().any(|p| match *p {
                ProcessFault::Kill { agent, at } => {
                    t >= at && self.restarted_after(agent, at).is_none_or(|r| t < r)
                }
                ProcessFault::Stop { from, to, .. } => (from..=to).contains(&t),
                ProcessFault::Restart { at, .. } | ProcessFault::RouterRestart { at } => {
                    instants && at == t
                }
            })
    }

    /// The ticks (below `ticks`) at which a fault has just ended and none is active.
    pub fn heal_points(&self, ticks: u64) -> Vec<u64> {
        let mut ends: Vec<u64> = self
            .spec
            .messages
            .iter()
            .filter_map(|m| m.ticks.end())
            .collect();
        for p in &self.spec.processes {
            match *p {
                // A stop to u64::MAX never ends, like a message fault's window to it.
                ProcessFault::Stop { to, .. } => ends.extend(to.checked_add(1)),
                ProcessFault::Restart { at, .. } | ProcessFault::RouterRestart { at } => {
                    ends.push(at)
                }
                ProcessFault::Kill { .. } => {}
            }
        }
        ends.sort_unstable();
        ends.dedup();
        ends.retain(|&e| e < ticks && !self.active(e, false));
        ends
    }

    /// The first tick after `e` at which a fault is active again (or an instant one
    /// happens), if any.
    pub fn next_fault(&self, e: u64, ticks: u64) -> Option<u64> {
        (e + 1..ticks).find(|&t| self.active(t, true))
    }
}

/// How long the run took to be coordinated again after a heal point.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Recovery {
    pub healed_at: u64,
    /// The first fully coordinated tick at or after `healed_at`, before the next fault;
    /// `None` if there was none.
    pub coordinated_at: Option<u64>,
    /// The next fault's tick, if one came before the run's end.
    pub next_fault: Option<u64>,
}

impl Recovery {
    pub fn ticks(&self) -> Option<u64> {
        self.coordinated_at.map(|c| c - self.healed_at)
    }

    /// Not coordinated before the next fault came: cut short, which says nothing of
    /// how long recovering takes (two router restarts in a row leave the first so).
    pub fn cut_short(&self) -> bool {
        self.coordinated_at.is_none() && self.next_fault.is_some()
    }
}

/// Recovery after every heal point, from each tick's "fully coordinated" flag.
pub fn recovery(s: &Schedule, coordinated: &[bool]) -> Vec<Recovery> {
    let ticks = coordinated.len() as u64;
    s.heal_points(ticks)
        .into_iter()
        .map(|e| {
            let next_fault = s.next_fault(e, ticks);
            Recovery {
                healed_at: e,
                coordinated_at: (e..next_fault.unwrap_or(ticks)).find(|&t| coordinated[t as usize]),
                next_fault,
            }
        })
        .collect()
}

/// Whether an agent is expected to decide.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Presence {
    Up,
    /// Killed or stopped by an injected fault.
    Down,
    /// Started again (or continued, or its router restarted) at tick `since`: expected
    /// again from the first later tick that starts with its liveliness token up since an
    /// earlier tick. (Zenoh declares a reconnecting client's token and subscriptions in
    /// one burst, but not necessarily the subscriptions first: a tick published the
    /// moment the token is seen could still miss the agent.)
    Rejoining {
        since: u64,
    },
}

impl Presence {
    /// Settle at the start of tick `t`, given the tick in which the agent's token was
    /// last seen coming up (`None`: it is down); then, is the agent excused from deciding
    /// in `t`?
    pub fn excused(&mut self, t: u64, up_since: Option<u64>) -> bool {
        if let Presence::Rejoining { since } = *self {
            if t > since && up_since.is_some_and(|u| u < t) {
                *self = Presence::Up;
            }
        }
        *self != Presence::Up
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn schedule(spec: &str) -> Schedule {
        let names: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        Schedule {
            spec: Spec::parse(spec).unwrap().resolve(&names).unwrap(),
        }
    }

    #[test]
    fn actions_come_at_their_ticks() {
        let s = schedule("kill=a@3,restart=a@6,stop=b@2..4,router-restart@8,restart=c@4");
        assert_eq!(s.actions(2), vec![Action::Stop(1)]);
        assert_eq!(s.actions(3), vec![Action::Kill(0)]);
        assert_eq!(s.actions(4), vec![Action::Restart(2)]);
        assert_eq!(s.actions(5), vec![Action::Cont(1)]);
        assert_eq!(s.actions(6), vec![Action::Restart(0)]);
        assert_eq!(s.actions(8), vec![Action::RouterRestart]);
        assert!(s.actions(7).is_empty());
    }

    #[test]
    fn heal_points_and_recovery() {
        let s = schedule("drop=1@2..3,kill=a@5,restart=a@8,stop=b@11..12");
        // drop ends at 4; the kill ends with the restart at 8; the stop ends at 13.
        assert_eq!(s.heal_points(20), vec![4, 8, 13]);
        assert_eq!(s.next_fault(4, 20), Some(5));
        assert_eq!(s.next_fault(13, 20), None);
        let mut c = vec![true; 20];
        for t in [2, 3, 5, 6, 7, 8, 9, 11, 12, 13, 14] {
            c[t] = false;
        }
        let r = recovery(&s, &c);
        let ticks: Vec<Option<u64>> = r.iter().map(Recovery::ticks).collect();
        assert_eq!(ticks, vec![Some(0), Some(2), Some(2)]);
        // A fault still active hides an end; a permanent kill never heals.
        assert_eq!(schedule("drop=1@2..3,drop=1@3..6").heal_points(20), vec![7]);
        assert!(schedule("kill=a@3").heal_points(20).is_empty());
        assert!(schedule("drop=0.1").heal_points(20).is_empty());
        // Not coordinated before the next fault: not recovered.
        let s = schedule("drop=1@2..3,drop=1@5..6");
        let mut c = vec![true; 10];
        c[2..7].fill(false);
        let r = recovery(&s, &c);
        assert_eq!(r[0].coordinated_at, None);
        assert!(r[0].cut_short());
        // Never coordinated again, and no fault to blame: not recovered, not cut short.
        let s = schedule("drop=1@2..3");
        let mut c = vec![true; 10];
        c[2..].fill(false);
        let r = recovery(&s, &c);
        assert_eq!((r[0].coordinated_at, r[0].cut_short()), (None, false));
    }

    /// A window to u64::MAX, the last tick there is, never ends: its end is not tick 0.
    #[test]
    fn a_window_to_the_last_tick_never_ends() {
        let s = schedule(&format!("stop=b@3..{}", u64::MAX));
        // No SIGCONT at tick 0 for an agent not yet stopped, and none ever after.
        assert!(s.actions(0).is_empty());
        assert_eq!(s.actions(3), vec![Action::Stop(1)]);
        assert!(s.heal_points(20).is_empty());
        // Nor a heal point at tick 0 for a message fault that starts at 5.
        let d = schedule(&format!("drop=1@5..{}", u64::MAX));
        assert!(d.heal_points(20).is_empty());
        assert!(recovery(&d, &[true; 20]).is_empty());
    }

    #[test]
    fn presence_comes_back_with_the_token() {
        let mut p = Presence::Rejoining { since: 5 };
        assert!(p.excused(5, Some(5)));
        assert!(p.excused(6, None));
        // Up since tick 7 itself: not yet.
        assert!(p.excused(7, Some(7)));
        assert!(!p.excused(8, Some(7)));
        assert_eq!(p, Presence::Up);
        // A link that outlived a stop: the token never went.
        let mut q = Presence::Rejoining { since: 5 };
        assert!(!q.excused(6, Some(0)));
        let mut d = Presence::Down;
        assert!(d.excused(9, Some(0)));
    }
}
