//! diagnostics: per-joint displacement vs bound on reachable cells
use planner::Problem;
use planner::cost::Vertex;
use planner::grid::{Grid, Workspace};
use robot::RobotModel;
fn main() {
    let model = RobotModel::default_herb();
    let p = Problem::example(&model).unwrap();
    let grid = Grid::over(&Workspace::handover(&model).unwrap(), 45f64.to_radians(), 0.15).unwrap();
    let r = p.giver_ik().bound_reference(&p.spec().q_giver);
    let mut hist = [0usize; 7];
    let mut ratios = Vec::new();
    for i in (0..grid.len()).step_by(37) {
        let x = grid.point(i);
        let v = Vertex::of(&p, &x);
        let Some(b) = p.giver_ik().displacement_bound(&v.giver_target, &r) else { continue };
        let Ok(s) = v.solve_giver(&p) else { continue };
        let d: Vec<f64> = (0..7).map(|k| (s.q[k] - p.spec().q_giver[k]).abs()).collect();
        let (jmax, m) = d.iter().enumerate().fold((0, 0.0), |a, (k, &v)| if v > a.1 { (k, v) } else { a });
        if m < 1.2 { hist[jmax] += 1; ratios.push(b / m); }
    }
    ratios.sort_by(f64::total_cmp);
    println!("argmax joint histogram (m<1.2): {hist:?}");
    println!("bound/actual quartiles: {:.2} {:.2} {:.2}", ratios[ratios.len()/4], ratios[ratios.len()/2], ratios[3*ratios.len()/4]);
}
