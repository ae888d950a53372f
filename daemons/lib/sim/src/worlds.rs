//! The buildings of the scenarios. Each is laid out so the walk starts at the world origin
//! heading +x, with the device at its carrying height above the floor: the frame in which
//! an estimator that starts at the origin with zero yaw also works, so its cloud and the
//! ground truth need no large initial transform.

use nalgebra::{Point3, Vector2};

use crate::world::{Fill, Opening, World};

/// Corridor and room height, m.
const HEIGHT_M: f64 = 2.8;

fn door(at_m: f64) -> Opening {
    Opening { from_m: at_m - 0.5, to_m: at_m + 0.5, bottom_m: 0.0, top_m: 2.1, fill: Fill::Recess { depth_m: 0.12 } }
}

/// A window front from `from_m` to `to_m`: glass panes between 8 cm mullions, sill at 0.9 m.
fn window_front(from_m: f64, to_m: f64) -> Vec<Opening> {
    let pane = 1.4;
    let mullion = 0.08;
    let mut out = Vec::new();
    let mut s = from_m;
    while s + pane <= to_m + 1e-9 {
        out.push(Opening { from_m: s, to_m: s + pane, bottom_m: 0.9, top_m: 2.5, fill: Fill::Glass });
        s += pane + mullion;
    }
    out
}

fn v(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

/// A box standing on the floor at `floor_z`: x and y extents, height.
fn furniture(w: &mut World, x: [f64; 2], y: [f64; 2], floor_z: f64, height: f64) {
    w.add_box(Point3::new(x[0], y[0], floor_z), Point3::new(x[1], y[1], floor_z + height));
}

/// A lamp under the ceiling.
fn lamp(w: &mut World, x: [f64; 2], y: [f64; 2], ceiling_z: f64) {
    w.add_box(Point3::new(x[0], y[0], ceiling_z - 0.08), Point3::new(x[1], y[1], ceiling_z));
}

/// The paper's experiment: an L-shaped institute corridor, 2.4 m wide, 29 m along +x, a
/// left turn, 21 m along +y; the walk goes 25 m, turns, and goes 19 m. Doors, a 12 m window
/// front, cabinets, a bench, pillars and lamps. Returns the world and the walk's waypoints.
pub fn corridor(carry_height_m: f64) -> (World, Vec<Vector2<f64>>) {
    let mut w = World::new();
    let floor = -carry_height_m;
    let ceiling = floor + HEIGHT_M;
    let (half, x0, xc, y1) = (1.2, -3.0, 25.0, 22.0);
    // Leg 1 along +x, leg 2 along +y from the corner at x = 25.
    w.add_floor([x0, xc + half], [-half, half], floor);
    w.add_ceiling([x0, xc + half], [-half, half], ceiling);
    w.add_floor([xc - half, xc + half], [half, y1], floor);
    w.add_ceiling([xc - half, xc + half], [half, y1], ceiling);
    // Walls go with the corridor on their left.
    w.add_wall(v(x0, half), v(x0, -half), floor, HEIGHT_M, &[]); // back wall
    w.add_wall(v(x0, -half), v(xc + half, -half), floor, HEIGHT_M, &[door(7.0), door(15.0), door(23.0)]);
    w.add_wall(v(xc + half, -half), v(xc + half, y1), floor, HEIGHT_M, &[door(7.0), door(15.5)]);
    w.add_wall(v(xc + half, y1), v(xc - half, y1), floor, HEIGHT_M, &[door(1.2)]); // end wall
    w.add_wall(v(xc - half, y1), v(xc - half, half), floor, HEIGHT_M, &[door(9.0)]);
    let mut left = window_front(9.0, 21.0);
    left.push(door(4.0));
    left.push(door(24.0));
    w.add_wall(v(xc - half, half), v(x0, half), floor, HEIGHT_M, &left);
    // Clutter along the walls, clear of the walking line.
    furniture(&mut w, [9.0, 9.9], [-half, -0.75], floor, 1.9); // cabinet
    furniture(&mut w, [10.0, 10.9], [-half, -0.75], floor, 1.1);
    furniture(&mut w, [16.5, 16.9], [-half, -0.8], floor, HEIGHT_M); // pillar
    furniture(&mut w, [4.0, 6.0], [0.8, half], floor, 0.45); // bench under the windows
    furniture(&mut w, [19.0, 19.4], [-half, -0.8], floor, 0.7); // bin
    furniture(&mut w, [xc - half, xc - half + 0.4], [4.0, 4.4], floor, HEIGHT_M); // pillar
    furniture(&mut w, [xc + 0.7, xc + half], [11.0, 12.2], floor, 1.2); // shelf
    furniture(&mut w, [xc - half, xc - 0.8], [16.0, 16.6], floor, 0.9); // box
    for k in 0..7 {
        let x = -1.0 + 4.0 * k as f64;
        lamp(&mut w, [x, x + 1.2], [-0.15, 0.15], ceiling);
    }
    for k in 0..5 {
        let y = 3.0 + 4.0 * k as f64;
        lamp(&mut w, [xc - 0.15, xc + 0.15], [y, y + 1.2], ceiling);
    }
    (w, vec![v(0.0, 0.0), v(xc, 0.0), v(xc, y1 - 3.0)])
}

/// A ring corridor around a block of rooms, 2.5 m wide; the walk goes once round it and
/// ends where it started. Returns the world and the walk's waypoints.
pub fn ring(carry_height_m: f64) -> (World, Vec<Vector2<f64>>) {
    let mut w = World::new();
    let floor = -carry_height_m;
    let ceiling = floor + HEIGHT_M;
    let half = 1.25;
    // The walking line is the rectangle x ∈ [−8, 8], y ∈ [0, 10].
    let (xo, yo0, yo1) = (8.0 + half, -half, 10.0 + half); // outer walls
    let (xi, yi0, yi1) = (8.0 - half, half, 10.0 - half); // inner block
    for (x, y) in [([-xo, xo], [yo0, yi0]), ([-xo, xo], [yi1, yo1]), ([-xo, -xi], [yi0, yi1]), ([xi, xo], [yi0, yi1])] {
        w.add_floor(x, y, floor);
        w.add_ceiling(x, y, ceiling);
    }
    // Outer walls, counter-clockwise seen from above, corridor on their left.
    w.add_wall(v(-xo, yo0), v(xo, yo0), floor, HEIGHT_M, &[door(4.0), door(12.0)]);
    w.add_wall(v(xo, yo0), v(xo, yo1), floor, HEIGHT_M, &[door(6.0)]);
    w.add_wall(v(xo, yo1), v(-xo, yo1), floor, HEIGHT_M, &window_front(3.0, 14.0));
    w.add_wall(v(-xo, yo1), v(-xo, yo0), floor, HEIGHT_M, &[door(5.0)]);
    // The inner block, clockwise, so the corridor is on the walls' left too.
    w.add_wall(v(-xi, yi0), v(-xi, yi1), floor, HEIGHT_M, &[door(3.0)]);
    w.add_wall(v(-xi, yi1), v(xi, yi1), floor, HEIGHT_M, &[door(4.0), door(10.0)]);
    w.add_wall(v(xi, yi1), v(xi, yi0), floor, HEIGHT_M, &[]);
    w.add_wall(v(xi, yi0), v(-xi, yi0), floor, HEIGHT_M, &[door(2.5), door(8.0)]);
    furniture(&mut w, [-2.0, -1.1], [yo0, yo0 + 0.45], floor, 1.9);
    furniture(&mut w, [-5.0, -4.6], [yi0 - 0.4, yi0], floor, HEIGHT_M);
    furniture(&mut w, [xo - 0.45, xo], [3.0, 4.2], floor, 1.0);
    furniture(&mut w, [-3.0, -1.0], [yo1 - 0.4, yo1], floor, 0.45);
    furniture(&mut w, [-xo, -xo + 0.4], [2.0, 2.4], floor, 0.8);
    for k in 0..4 {
        let x = -6.0 + 4.0 * k as f64;
        lamp(&mut w, [x, x + 1.2], [-0.15, 0.15], ceiling);
        lamp(&mut w, [x, x + 1.2], [9.85, 10.15], ceiling);
    }
    let waypoints = vec![v(0.0, 0.0), v(8.0, 0.0), v(8.0, 10.0), v(-8.0, 10.0), v(-8.0, 0.0), v(0.0, 0.0)];
    (w, waypoints)
}

/// A 6 m × 5 m room with a table in the middle, the sensor held above it at the origin.
pub fn room(sensor_height_m: f64) -> World {
    let mut w = World::new();
    let floor = -sensor_height_m;
    let ceiling = floor + HEIGHT_M;
    let (x, y) = ([-2.5, 3.5], [-2.0, 3.0]);
    w.add_floor(x, y, floor);
    w.add_ceiling(x, y, ceiling);
    w.add_wall(v(x[0], y[0]), v(x[1], y[0]), floor, HEIGHT_M, &[door(1.0)]);
    w.add_wall(v(x[1], y[0]), v(x[1], y[1]), floor, HEIGHT_M, &window_front(0.8, 4.0));
    w.add_wall(v(x[1], y[1]), v(x[0], y[1]), floor, HEIGHT_M, &[]);
    w.add_wall(v(x[0], y[1]), v(x[0], y[0]), floor, HEIGHT_M, &[]);
    furniture(&mut w, [-0.7, 0.7], [-0.5, 0.5], floor, sensor_height_m - 0.3); // table
    furniture(&mut w, [-2.5, -1.9], [0.5, 2.5], floor, 2.0); // shelf
    furniture(&mut w, [2.0, 3.0], [2.4, 3.0], floor, 0.8); // cabinet
    w
}
