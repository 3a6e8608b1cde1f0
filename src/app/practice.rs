//! The practice game's hints: the practice is there to try the controls, so it suggests a
//! bump (the same kind as the robot), a wait (the robot picks on its own) and a pick of the
//! participant's own (a kind the robot does not go for), each once.
//!
//! A hint is made from the game as it stands, not from a script: the robot's next choice
//! (`pi*` of the state), what the table still holds and what the participant has already
//! tried. It looks ahead through the steps left (the robot is deterministic) and suggests the
//! move that still lets the most of the untried moves be shown, so it never asks for a move
//! that the state does not allow, nor for one that leaves a later hint with nothing to ask.

use crate::api::PracticeHint;
use crate::game::{Action, Kinds, PolicyTable, State, legal_actions};
use crate::study::turn::turn as play_one;
use crate::study::words::words_of;

/// What the practice asks the participant to try, in the order it prefers them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Try {
    Bump,
    Pick,
    Wait,
}

impl Try {
    const ALL: [Try; 3] = [Try::Bump, Try::Pick, Try::Wait];

    fn word(self) -> &'static str {
        match self {
            Try::Bump => "bump",
            Try::Pick => "pick",
            Try::Wait => "wait",
        }
    }

    fn bit(self) -> u8 {
        match self {
            Try::Bump => 1,
            Try::Pick => 2,
            Try::Wait => 4,
        }
    }

    /// What a turn showed: a bump, a pick of the participant's own, or a wait while the
    /// robot picked.
    pub fn shown_by(human: Action, robot: Action, collision: bool) -> Option<Try> {
        match (human, robot) {
            _ if collision => Some(Try::Bump),
            (Action::Pick(_), _) => Some(Try::Pick),
            (Action::None, Action::Pick(_)) => Some(Try::Wait),
            (Action::None, Action::None) => None,
        }
    }
}

/// A played turn of the practice: the human's and the robot's moves, and whether they bumped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Played {
    pub human: Action,
    pub robot: Action,
    pub collision: bool,
}

fn tried(history: &[Played]) -> u8 {
    history.iter().filter_map(|t| Try::shown_by(t.human, t.robot, t.collision)).fold(0, |m, t| m | t.bit())
}

/// The most of the untried moves (`!shown`) that can still be shown from `state`, with the
/// robot replying by `robot`.
fn best_reachable(robot: &PolicyTable, state: &State, shown: u8) -> u32 {
    if state.is_terminal() || shown == 7 {
        return 0;
    }
    legal_actions(state)
        .into_iter()
        .filter_map(|h| {
            let out = play_one(state, h, robot)?;
            let gain = Try::shown_by(h, out.robot, out.collision).filter(|t| shown & t.bit() == 0);
            let now = shown | gain.map_or(0, Try::bit);
            Some(u32::from(gain.is_some()) + best_reachable(robot, &out.next, now))
        })
        .max()
        .unwrap_or(0)
}

fn article(kinds: &Kinds, kind: &str) -> String {
    words_of(kinds, kind).a
}

fn key(kinds: &Kinds, kind: &str) -> char {
    words_of(kinds, kind).key
}

/// "a duck (D)" or "a duck (D) or a lego (L)".
fn choices(kinds: &Kinds, names: &[&str]) -> String {
    names.iter().map(|k| format!("{} ({})", article(kinds, k), key(kinds, k))).collect::<Vec<_>>().join(" or ")
}

/// The hint for the next move of a practice game in `state` after `history`; `None` once the
/// game is over.
pub fn hint(kinds: &Kinds, robot: &PolicyTable, state: &State, history: &[Played]) -> Option<PracticeHint> {
    if state.is_terminal() {
        return None;
    }
    let shown = tried(history);
    let robot_next = robot.policy(state)?.robot;
    let goes = match robot_next {
        Action::Pick(k) => Some(kinds.name(k)),
        Action::None => None,
    };
    // Each legal move: what it shows, and how many untried moves it leaves within reach.
    let moves: Vec<(Action, Option<Try>, u32)> = legal_actions(state)
        .into_iter()
        .filter_map(|h| {
            let out = play_one(state, h, robot)?;
            let gain = Try::shown_by(h, out.robot, out.collision).filter(|t| shown & t.bit() == 0);
            let reach = u32::from(gain.is_some()) + best_reachable(robot, &out.next, shown | gain.map_or(0, Try::bit));
            Some((h, gain, reach))
        })
        .collect();
    let best = moves.iter().map(|m| m.2).max().unwrap_or(0);
    let chosen = Try::ALL.into_iter().find(|t| moves.iter().any(|m| m.1 == Some(*t) && m.2 == best)).filter(|_| best > 0);
    let Some(t) = chosen else {
        let left: Vec<&str> = kinds.names().iter().zip(&state.counts.0).filter(|(_, c)| **c > 0).map(|(k, _)| k.as_str()).collect();
        let text = match goes {
            Some(r) => format!("You have tried the controls. The robot is going for {}: finish the game as you like.", article(kinds, r)),
            None => format!("You have tried the controls. The robot waits this step: pick {} or wait (W), as you like.", choices(kinds, &left)),
        };
        let mut actions: Vec<String> = left.iter().map(|k| k.to_string()).collect();
        actions.push("none".into());
        return Some(PracticeHint { try_next: "free".into(), actions, text });
    };
    let actions: Vec<Action> = moves.iter().filter(|m| m.1 == Some(t) && m.2 == best).map(|m| m.0).collect();
    let names: Vec<&str> = actions.iter().map(|&a| kinds.action_name(a)).collect();
    let text = match (t, goes) {
        (Try::Bump, Some(r)) => format!("Try a bump first: the robot is going for {}. Pick {} too ({}) and see what happens.", article(kinds, r), article(kinds, r), key(kinds, r)),
        (Try::Wait, Some(r)) => format!("Now wait (W) and watch the robot pick {} on its own.", article(kinds, r)),
        (Try::Pick, Some(r)) => format!("Now pick something yourself: the robot is going for {}, so pick {} to avoid a bump.", article(kinds, r), choices(kinds, &names)),
        (Try::Pick, None) => format!("The robot waits this step: pick {} yourself.", choices(kinds, &names)),
        // A bump and a wait both need the robot to go for something.
        (Try::Bump | Try::Wait, None) => unreachable!("a bump or a wait is only shown while the robot picks"),
    };
    Some(PracticeHint { try_next: t.word().into(), actions: names.into_iter().map(str::to_string).collect(), text })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::game::{Solver, TIE_TOLERANCE, check_action};

    fn shipped() -> crate::study::Study {
        crate::study::Study::parse(&std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/study.toml")).unwrap()).unwrap()
    }

    /// Every game a participant can play from `state` (any legal moves), checking each hint on
    /// the way: the moves it names are legal and do what it says. Returns, for the paths that
    /// follow the hints, what they showed.
    fn walk(kinds: &Kinds, robot: &PolicyTable, state: &State, history: &mut Vec<Played>, followed: bool, shown_on_hinted_paths: &mut Vec<u8>) {
        let Some(h) = hint(kinds, robot, state, history) else {
            assert!(state.is_terminal());
            if followed {
                shown_on_hinted_paths.push(tried(history));
            }
            return;
        };
        assert!(!h.actions.is_empty(), "{h:?}");
        let robot_next = robot.policy(state).unwrap().robot;
        for a in &h.actions {
            let a = kinds.parse_action(a).unwrap();
            check_action(kinds, state, "you", a).unwrap_or_else(|e| panic!("hint {h:?} names an illegal move in {state:?}: {e}"));
            let out = play_one(state, a, robot).unwrap();
            let shows = Try::shown_by(a, out.robot, out.collision);
            match h.try_next.as_str() {
                "bump" => assert!(out.collision && a == robot_next, "{h:?}"),
                "wait" => assert!(a == Action::None && robot_next != Action::None, "{h:?}"),
                "pick" => assert!(matches!(a, Action::Pick(_)) && !out.collision, "{h:?}"),
                "free" => {}
                other => panic!("unknown hint {other}"),
            }
            if h.try_next != "free" {
                assert_eq!(shows.map(Try::word), Some(h.try_next.as_str()), "{h:?}");
            }
        }
        for a in legal_actions(state) {
            let out = play_one(state, a, robot).unwrap();
            let hinted = h.actions.iter().any(|x| kinds.parse_action(x).unwrap() == a);
            history.push(Played { human: a, robot: out.robot, collision: out.collision });
            walk(kinds, robot, &out.next, history, followed && hinted, shown_on_hinted_paths);
            history.pop();
        }
    }

    #[test]
    fn on_every_path_of_the_practice_every_hinted_move_is_legal_and_following_them_tries_everything() {
        let study = shipped();
        let practice = &study.practice;
        let robot = Solver::covering([&practice.game]).solve(&practice.weights, study.gamma, TIE_TOLERANCE);
        let mut shown = Vec::new();
        walk(&study.kinds, &robot, &practice.game.start(), &mut Vec::new(), true, &mut shown);
        assert!(!shown.is_empty());
        // Following the hints shows a bump, a pick and a wait, whichever of them the hints offer.
        assert!(shown.iter().all(|&s| s == 7), "{shown:?}");
        // The first hint is the bump, as the practice page announces.
        let first = hint(&study.kinds, &robot, &practice.game.start(), &[]).unwrap();
        assert_eq!(first.try_next, "bump", "{first:?}");
    }

    #[test]
    fn after_the_bump_the_pick_comes_before_the_wait_and_a_wait_out_of_turn_leaves_no_impossible_hint() {
        // The path: the scripted bump, then a wait, left two ducks, one step and a
        // robot going for a duck, and asked for "a different kind". Now the hint after the
        // bump asks for the pick while a kind other than the robot's is still there.
        let study = shipped();
        let practice = &study.practice;
        let robot = Solver::covering([&practice.game]).solve(&practice.weights, study.gamma, TIE_TOLERANCE);
        let kinds = &study.kinds;
        let play = |state: &State, history: &mut Vec<Played>, a: Action| {
            let out = play_one(state, a, &robot).unwrap();
            history.push(Played { human: a, robot: out.robot, collision: out.collision });
            out.next
        };
        let start = practice.game.start();
        let mut history = Vec::new();
        let bump = robot.policy(&start).unwrap().robot;
        let after_bump = play(&start, &mut history, bump);
        let h = hint(kinds, &robot, &after_bump, &history).unwrap();
        assert_eq!(h.try_next, "pick", "{h:?}");
        // Waiting instead: whatever is left, the hint names only legal moves and no pick
        // that cannot be made.
        let mut waited = history.clone();
        let after_wait = play(&after_bump, &mut waited, Action::None);
        if let Some(h) = hint(kinds, &robot, &after_wait, &waited) {
            for a in &h.actions {
                check_action(kinds, &after_wait, "you", kinds.parse_action(a).unwrap()).unwrap();
            }
            assert_ne!(h.try_next, "pick", "{h:?}");
        }
        // Following it: the pick, then the wait the hint asks for next.
        let pick = kinds.parse_action(&h.actions[0]).unwrap();
        let after_pick = play(&after_bump, &mut history, pick);
        let h = hint(kinds, &robot, &after_pick, &history).unwrap();
        assert_eq!(h.try_next, "wait", "{h:?}");
    }

    #[test]
    fn hints_hold_for_other_practice_games_too() {
        // Other tables and robots: 3 kinds, a robot that waits, a longer horizon.
        let kinds = Kinds::new(["duck", "lego", "apple"]).unwrap();
        for (w, counts, horizon) in [
            (vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.0, -0.5], vec![2, 1, 1], 4),
            (vec![2.0, 2.0, 2.0, -2.0, -2.0, -2.0, -0.5], vec![1, 1, 1], 3),
            (vec![-1.0, -1.0, -1.0, 2.0, 2.0, 2.0, -0.5], vec![1, 0, 2], 3),
        ] {
            let game = crate::game::Context::with_horizon(&kinds, counts, horizon).unwrap();
            let weights = crate::game::Weights::new(&kinds, w).unwrap();
            let robot = Solver::covering([&game]).solve(&weights, crate::game::Gamma::new(1.0).unwrap(), TIE_TOLERANCE);
            let mut shown = Vec::new();
            walk(&kinds, &robot, &game.start(), &mut Vec::new(), true, &mut shown);
            assert!(!shown.is_empty());
        }
    }
}
