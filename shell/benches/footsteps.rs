//! What the footstep planner costs here: twenty courses of the planning workload
//! (`untether_shell::bench::planning`: 3 m, ten patches, the map's 2 cm grid),
//! each planned from the start and replanned a third of the way along after a
//! new patch lands under a footstep to come.
//!
//! `cargo bench -p untether-shell --bench footsteps` prints, for plans and
//! replans, the median and the slowest time (best of five runs each), the
//! states expanded, and the courses with no plan.

use std::time::{Duration, Instant};

use untether_shell::bench::planning::{GOAL, clearance, patches, plan, planner, replan_case};

const COURSES: u64 = 20;
const RUNS: usize = 5;

/// The best of `RUNS` timings of `f`, and its last result.
fn best<T>(mut f: impl FnMut() -> T) -> (Duration, T) {
    let mut fastest = Duration::MAX;
    let mut last = None;
    for _ in 0..RUNS {
        let started = Instant::now();
        let r = f();
        fastest = fastest.min(started.elapsed());
        last = Some(r);
    }
    (fastest, last.expect("RUNS > 0"))
}

fn summary(what: &str, mut times: Vec<Duration>, states: &[usize], failed: usize) {
    times.sort();
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    let mut states = states.to_vec();
    states.sort();
    println!(
        "{what}: {} of {COURSES} planned; median {:.2} ms, slowest {:.2} ms; states expanded median {}, most {}; {failed} without a plan",
        times.len(),
        ms(times[times.len() / 2]),
        ms(*times.last().expect("a plan")),
        states[states.len() / 2],
        states.last().expect("a plan"),
    );
}

fn main() {
    let planner = planner();
    let (mut plans, mut replans) = (Vec::new(), Vec::new());
    let (mut plan_states, mut replan_states) = (Vec::new(), Vec::new());
    let (mut no_plan, mut no_replan) = (0, 0);
    for k in 0..COURSES {
        let p = patches(k);
        let c = clearance(&p);
        let (t, planned) = best(|| plan(&planner, &c));
        let Ok(planned) = planned else {
            no_plan += 1;
            continue;
        };
        plans.push(t);
        plan_states.push(planned.expansions);
        let Some((more, start)) = replan_case(&p, &planned) else {
            continue;
        };
        let again = clearance(&more);
        let (t, replanned) = best(|| planner.plan(&start, GOAL, &again));
        match replanned {
            Ok(r) => {
                replans.push(t);
                replan_states.push(r.expansions);
            }
            Err(_) => no_replan += 1,
        }
    }
    summary("plan (3 m, 10 patches)", plans, &plan_states, no_plan);
    summary(
        "replan (a patch under a footstep ahead)",
        replans,
        &replan_states,
        no_replan,
    );
}
