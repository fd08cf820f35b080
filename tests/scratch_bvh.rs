#[test]
fn t() {
    let (h, l) = dispbake::samples::sword_pair();
    let pair = dispbake::Pair::new(&h, &l).unwrap();
    for _ in 0..3 {
        let s = std::time::Instant::now();
        let b = dispbake::cull::Bvh::build(&pair.high);
        let o = s.elapsed().as_secs_f64() * 1e3;
        let s = std::time::Instant::now();
        let t = dispbake::cull::Octree::build(&pair.high);
        println!(
            "bvh {o:.1} ms ({} nodes), octree {:.1} ms",
            b.stats().nodes,
            s.elapsed().as_secs_f64() * 1e3
        );
        drop(t);
    }
}
