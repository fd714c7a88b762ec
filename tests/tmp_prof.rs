use candle_core::DType;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::Instant;
use zoo::imitation::discriminator::{DiscConfig, Discriminator, Pairs};
#[test]
fn prof() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut d = Discriminator::new(11, 3, DiscConfig::default(), DType::F32, &mut rng).unwrap();
    let o: Vec<f64> = (0..11000).map(|i| (i as f64 * 0.37).sin()).collect();
    let a: Vec<f64> = (0..3000).map(|i| (i as f64 * 0.11).cos()).collect();
    d.update_norm(&o, &a);
    let seg = vec![(0..1000).collect::<Vec<_>>()];
    let p = Pairs { obs: &o, actions: &a, segments: &seg };
    for _ in 0..4 {
        let t = Instant::now();
        let (obj, _) = d.objective(&p, &p).unwrap();
        let t1 = t.elapsed().as_secs_f64();
        let g = obj.sum_all().unwrap().backward().unwrap();
        let t2 = t.elapsed().as_secs_f64();
        let grads = d.nets.particle_grads(&g).unwrap();
        let mut parts = d.nets.particles().unwrap();
        let t3 = t.elapsed().as_secs_f64();
        d.svgd.svgd_step(&mut parts, &grads);
        let t4 = t.elapsed().as_secs_f64();
        d.nets.set_particles(&parts).unwrap();
        let t5 = t.elapsed().as_secs_f64();
        println!(
            "objective {:.1} backward {:.1} extract {:.1} svgd {:.1} set {:.1} ms",
            t1 * 1e3,
            (t2 - t1) * 1e3,
            (t3 - t2) * 1e3,
            (t4 - t3) * 1e3,
            (t5 - t4) * 1e3
        );
    }
}
