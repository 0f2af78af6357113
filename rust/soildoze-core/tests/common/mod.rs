//! Shared by the integration tests: a blade driven at random over a scene's grid.
use soildoze_core::rng::Rng;
use soildoze_core::tool::blade::BladePose;

/// Random blade motion: every 50 steps a new command (speed forward or back, a turn, a
/// vertical rate, a face angle), the blade kept over an 8 x 3 m grid and between 0.4 m
/// below and 0.2 m above its ground.
pub struct RandomBlade {
    rng: Rng,
    dt: f64,
    step: usize,
    /// The blade's pose now.
    pub pose: BladePose,
    /// Its velocity now, world, m/s.
    pub velocity: [f64; 3],
}

impl RandomBlade {
    /// A driver seeded with `seed`, for time step `dt`.
    pub fn new(seed: u64, dt: f64) -> Self {
        let pose = BladePose { edge: [1.0, 0.0, -0.1], yaw: 0.0, angle: 80f64.to_radians() };
        Self { rng: Rng::new(seed), dt, step: 0, pose, velocity: [0.5, 0.0, 0.0] }
    }

    /// Advances one step and returns the new pose and velocity.
    pub fn next(&mut self) -> (BladePose, [f64; 3]) {
        if self.step % 50 == 0 {
            let speed = self.rng.uniform(-0.4, 1.2);
            self.pose.yaw += self.rng.uniform(-0.3, 0.3);
            let vz = self.rng.uniform(-0.3, 0.3);
            let f = self.pose.forward();
            self.velocity = [speed * f[0], speed * f[1], vz];
            self.pose.angle = self.rng.uniform(50f64, 110.0).to_radians();
        }
        self.step += 1;
        for (p, v) in self.pose.edge.iter_mut().zip(self.velocity) {
            *p += v * self.dt;
        }
        self.pose.edge[0] = self.pose.edge[0].clamp(0.2, 7.8);
        self.pose.edge[1] = self.pose.edge[1].clamp(-1.3, 1.3);
        self.pose.edge[2] = self.pose.edge[2].clamp(-0.4, 0.2);
        (self.pose, self.velocity)
    }
}
