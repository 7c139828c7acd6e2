//! Navigation in the controller (`navigate`): standing until the navigator
//! hands it a first step, then the crawl a cycle at a time, each next step asked
//! for late in the cycle before; a crawl ends with its cycle to stand, to wait,
//! at the goal, or with no path.

use untether_core::Real;
use untether_core::gait::{Gait, GaitKind};
use untether_core::protocol::{Behaviour, BehaviourKind, Goal};
use untether_core::safety::CROUCH;
use untether_core::time::Instant;

use super::{Active, Controller, Event, Running};
use crate::planning::Next;

/// A navigation as the controller runs it: standing until the navigator hands
/// it a step, then the crawl, each next cycle's step asked for late in the one
/// before ([`Controller::navigation_need`]).
#[derive(Clone, Debug)]
pub(super) struct Navigation {
    pub(super) goal: Goal,
    /// The crawl, once a step came; none while standing for one.
    pub(super) gait: Option<Gait>,
    /// Walk cycles of the crawls before this one (a stand between).
    pub(super) cycles_before: u64,
    /// The walk cycle whose step was last asked for.
    pub(super) asked: Option<u64>,
    /// The walk cycle the plan was last anchored for.
    pub(super) anchored: Option<u64>,
    /// The crawl ends with this walk cycle, the navigator having said this.
    pub(super) end_after: Option<(u64, Next)>,
}

/// What a navigation needs from its navigator: the step of walk cycle `cycle`,
/// which begins at `frame` (`[x, y, yaw]` in the body frame now), the cycle
/// before walking `steering` and `step_length`; or, `ahead` of it, the plan
/// anchored there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavNeed {
    /// Only the plan anchored at the cycle's frame, not yet its step.
    pub ahead: bool,
    /// The walk cycle, counted from the navigation's start.
    pub cycle: u64,
    /// Where its gait frame begins, in the body frame now.
    pub frame: [f64; 3],
    /// The steering of the cycle before.
    pub steering: f64,
    /// The step length of the cycle before, m.
    pub step_length: f64,
    /// Where each foot stands as the cycle begins, in its gait frame
    /// ([`Gait::planted_feet`]); `None` before the crawl begins.
    pub feet: Option<[[f64; 2]; 4]>,
}

/// How late in a crawl cycle the navigation asks for the next one's step.
const NAV_ASK_PHASE: f64 = 0.8;
/// How late in a crawl cycle the navigation anchors the plan at the next one's
/// frame.
const NAV_ANCHOR_PHASE: f64 = 0.65;
/// How long a navigation stands still after its blend before it asks for a
/// step: the body settles (a stand twists it on its gears' backlash), s.
const NAV_SETTLE_S: f64 = 0.5;

impl Controller {
    /// How many navigations have begun: the one running is new when this
    /// changed (not when it resumes after a hold or stands between crawls).
    pub fn navigations(&self) -> u64 {
        self.navigations
    }

    /// The running navigation's goal, if one runs.
    pub fn navigation_goal(&self) -> Option<Goal> {
        match &self.active {
            Some(Active {
                running: Running::Navigate(n),
                ..
            }) => Some(n.goal),
            _ => None,
        }
    }

    /// What the running navigation needs from its navigator at `now`, if one
    /// runs and needs something: standing, its first step; crawling, late in a
    /// cycle, the next cycle's (asked once a cycle).
    pub fn navigation_need(&mut self, now: Instant) -> Option<NavNeed> {
        if self.holding {
            return None;
        }
        let crawl = self.config.crawl.params(0.0);
        let Some(Active {
            running: Running::Navigate(n),
            since,
            blend,
            ..
        }) = &mut self.active
        else {
            return None;
        };
        if n.end_after.is_some() {
            return None;
        }
        match &mut n.gait {
            None => ((now - *since).secs() >= *blend + NAV_SETTLE_S).then_some(NavNeed {
                ahead: false,
                cycle: n.cycles_before,
                frame: [0.0; 3],
                steering: 0.0,
                step_length: crawl.step_length,
                feet: None,
            }),
            Some(gait) => {
                if now < gait.start() {
                    return None;
                }
                let (walked, phase) = gait.phase_at(now);
                let cycle = n.cycles_before + walked + 1;
                let ahead = match (phase, n.asked == Some(cycle), n.anchored == Some(cycle)) {
                    (p, false, _) if p >= NAV_ASK_PHASE => false,
                    (p, false, false) if p >= NAV_ANCHOR_PHASE => true,
                    _ => return None,
                };
                if ahead {
                    n.anchored = Some(cycle);
                }
                let next = gait.next_params();
                Some(NavNeed {
                    ahead,
                    cycle,
                    frame: gait.next_frame(now),
                    steering: next.steering,
                    step_length: next.step_length,
                    feet: Some(gait.planted_feet()),
                })
            }
        }
    }

    /// The navigator's answer to `need` at `now`: a step is walked (the crawl
    /// begins with it, or walks it next cycle); otherwise a crawl ends with the
    /// cycle under way and stands, waiting for a step, or at the goal, or with no
    /// path, which it says.
    pub fn navigation_step(&mut self, now: Instant, need: &NavNeed, next: Next) {
        let crawl = self.config.crawl.params(0.0);
        let Some(Active {
            running: Running::Navigate(n),
            ..
        }) = &mut self.active
        else {
            return;
        };
        n.asked = Some(need.cycle);
        let walk = match next {
            Next::Walk {
                step_length,
                steering,
                footholds,
            } => Some((
                untether_core::gait::GaitParams {
                    step_length,
                    steering,
                    ..crawl
                },
                footholds,
            )),
            _ => None,
        };
        if let Some(gait) = &mut n.gait {
            match walk {
                Some((params, footholds)) if gait.set_params(params).is_ok() => {
                    gait.set_footholds(footholds.map(Some));
                }
                // A step the gait refuses (none the planner makes) stands it.
                Some(_) => n.end_after = Some((need.cycle - 1, Next::Wait)),
                None => n.end_after = Some((need.cycle - 1, next)),
            }
            return;
        }
        match walk {
            Some((params, footholds)) => {
                let navigation = (**n).clone();
                self.begin_crawl(now, navigation, params, footholds);
            }
            None if next == Next::Wait => {}
            None => {
                let event = self.end_crawl(now, next, need.cycle);
                self.guide_event = self.guide_event.or(event);
            }
        }
    }

    /// Starts navigation's crawl at `now` with its first cycle `params`, landing
    /// on `footholds`, blended from the posture commanded; refused, it stops.
    fn begin_crawl(
        &mut self,
        now: Instant,
        navigation: Navigation,
        params: untether_core::gait::GaitParams,
        footholds: [[Real; 2]; 4],
    ) {
        let Ok(mut gait) = Gait::new(GaitKind::Crawl, params, self.geometry, now) else {
            self.guide_event = self.switch(Behaviour::Stop, now, Event::Refused);
            return;
        };
        gait.set_first_footholds(footholds.map(Some));
        let mut active = Active {
            running: Running::Navigate(Box::new(Navigation {
                gait: Some(gait),
                ..navigation
            })),
            kind: BehaviourKind::Navigate,
            since: now,
            from: self.targets.or(self.measured).unwrap_or(CROUCH),
            blend: 0.0,
        };
        let Some(blend) = self.blend_into(&mut active, now) else {
            self.guide_event = self.switch(Behaviour::Stop, now, Event::Refused);
            return;
        };
        active.blend = blend;
        Self::start_after_blend(&mut active, now);
        self.active = Some(active);
    }

    /// A navigation's crawl ends after `cycles` walk cycles: it stands, to wait
    /// for a step, or at the goal, or with no path (the event says which).
    pub(super) fn end_crawl(&mut self, now: Instant, said: Next, cycles: u64) -> Option<Event> {
        let Some(Active {
            running: Running::Navigate(n),
            ..
        }) = &self.active
        else {
            return None;
        };
        match said {
            Next::Arrived => self.switch(Behaviour::Stand, now, Event::Arrived),
            Next::NoPath => self.switch(Behaviour::Stand, now, Event::NoPath),
            Next::Wait | Next::Walk { .. } => {
                let goal = n.goal;
                let from = self.targets.or(self.measured).unwrap_or(CROUCH);
                if let Ok(Some(mut active)) = self.prepare(&Behaviour::Navigate(goal), now, from) {
                    if let Running::Navigate(n) = &mut active.running {
                        n.cycles_before = cycles;
                    }
                    self.active = Some(active);
                }
                None
            }
        }
    }
}
