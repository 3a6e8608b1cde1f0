//! One turn of a study game, as pure logic: the human's move, the robot's reply from `pi*`
//! of the state alone, and what follows. Storage and the answer are built around it.

use crate::game::{Action, JointAction, PolicyTable, State, step};

#[derive(Debug, Clone, PartialEq)]
pub struct TurnOutcome {
    pub robot: Action,
    pub collision: bool,
    pub reward: f64,
    pub next: State,
    /// The game ends with this turn.
    pub done: bool,
}

/// `None` when the robot has no move in `before`: a state outside its game, which a legal
/// move from a live game never reaches.
pub fn turn(before: &State, human: Action, robot: &PolicyTable) -> Option<TurnOutcome> {
    let reply = robot.policy(before)?.robot;
    let a = JointAction { human, robot: reply };
    let out = step(before, a);
    let done = out.next.is_terminal();
    Some(TurnOutcome { robot: reply, collision: out.collision, reward: robot.reward(before, a), next: out.next, done })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::game::{Solver, TIE_TOLERANCE};

    #[test]
    fn the_robot_replies_with_its_half_of_the_optimal_joint_action() {
        let study = crate::study::Study::parse(&std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/study.toml")).unwrap()).unwrap();
        let cfg = &study.configurations[0];
        let table = Solver::covering([&cfg.game]).solve(&cfg.weights, study.gamma, TIE_TOLERANCE);
        let start = cfg.game.start();
        let best = table.policy(&start).unwrap();
        let out = turn(&start, best.human, &table).unwrap();
        assert_eq!(out.robot, best.robot);
        assert_eq!(out.reward, table.reward(&start, best));
        assert_eq!(out.next, step(&start, best).next);
        assert_eq!(out.done, out.next.is_terminal());
    }
}
