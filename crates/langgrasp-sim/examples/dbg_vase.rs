use langgrasp_sim::ObjectModel;
use nalgebra::{Isometry3, Point3};
fn main() {
    let m = ObjectModel::new("vase").unwrap();
    for z in [0.01f32, 0.05, 0.09, 0.13, 0.17, 0.2, 0.24] {
        // march along -x from x = 0.2 to find the surface by distance
        let mut x = 0.2f32;
        while x > 0.0 && m.distance_to_point_m(&Point3::new(x, 0.013, z)) > 1e-5 { x -= 0.0001; }
        println!("z {z}: surface at x {x:.4} (dist {:.5})", m.distance_to_point_m(&Point3::new(x, 0.013, z)));
    }
    let _ = Isometry3::<f32>::identity();
}
