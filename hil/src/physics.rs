//! LittleDog's body in a physical world: one rapier3d multibody driven by joint
//! torques, on a ground with friction, among boxes.
//!
//! The settings follow what was measured to work (shared docs, HIL_PHYSICS): one
//! multibody with the body at its root and 12 revolute links, dt = 1 ms, one solver
//! substep, contact-manifold recycling off (a rolling 1 cm foot would keep a stale
//! contact point), our own PD torques applied equal and opposite to each joint's
//! parent and child (rapier's joint motors let a standing robot creep). Only the
//! body and the foot spheres collide, and only with the world.
//!
//! rapier works in `f32` and glam types; this module converts to the core's
//! nalgebra `f64` types at its boundary.

use nalgebra as na;
use rapier3d::prelude::*;
use untether_core::kinematics::{Leg, RobotGeometry};

/// Simulation step: the robot's 1 kHz PD period.
pub const DT: f64 = 0.001;
/// Standard gravity, m/s².
pub const GRAVITY: f64 = 9.81;

/// Mass properties and limits of the robot's body and links.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotModel {
    /// Kinematic geometry, shared with the onboard software.
    pub geometry: RobotGeometry,
    /// Body mass, kg.
    pub body_mass: f64,
    /// Body principal inertia about its centre (x, y, z), kg·m².
    pub body_inertia: [f64; 3],
    /// Half extents of the body's collision box, m.
    pub body_half_extents: [f64; 3],
    /// Mass of the hip link (between hip roll and hip pitch), kg.
    pub hip_mass: f64,
    /// Mass of the upper leg, kg.
    pub upper_leg_mass: f64,
    /// Mass of the lower leg with its foot, kg.
    pub lower_leg_mass: f64,
    /// Rotor inertia reflected to each joint, kg·m² (stabilises the damping term).
    pub armature: f64,
}

impl Default for RobotModel {
    /// LittleDog (../shared/reference/littledog.toml).
    fn default() -> Self {
        RobotModel {
            geometry: untether_core::kinematics::LITTLEDOG,
            body_mass: 1.800,
            body_inertia: [0.001625, 0.009178, 0.008794],
            body_half_extents: [0.13, 0.05, 0.025],
            hip_mass: 0.0623,
            upper_leg_mass: 0.1279,
            lower_leg_mass: 0.0464,
            armature: 3e-4,
        }
    }
}

impl RobotModel {
    /// Total mass, kg.
    pub fn total_mass(&self) -> f64 {
        self.body_mass + 4.0 * (self.hip_mass + self.upper_leg_mass + self.lower_leg_mass)
    }
}

/// A box in the world (an obstacle, a step).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldBox {
    /// Centre, world frame, m.
    pub center: [f64; 3],
    /// Yaw about world z, rad.
    pub yaw: f64,
    /// Size along its own x, y, z, m.
    pub size: [f64; 3],
}

/// The physical part of a scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct Terrain {
    /// Coulomb friction coefficient between feet and ground.
    pub friction: f64,
    /// Boxes on the ground.
    pub boxes: Vec<WorldBox>,
}

/// Where and how the robot starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartPose {
    /// Body position in the world on x and y, m (z follows from the legs).
    pub xy: [f64; 2],
    /// Heading, rad.
    pub yaw: f64,
    /// Joint angles, rad, in wire order.
    pub joint_angles: [f64; 12],
}

/// A standing posture that the robot holds on flat ground.
pub const STAND_ANGLES: [f64; 12] = [
    0.0, 0.665, -1.399, 0.0, 0.665, -1.399, 0.0, -0.665, 1.399, 0.0, -0.665, 1.399,
];

/// The ground truth of one foot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootTruth {
    /// Foot sphere centre, world frame, m.
    pub center: na::Vector3<f64>,
    /// Whether the foot touches anything.
    pub in_contact: bool,
    /// Contact force the world exerts on the foot (normal part), world frame, N.
    pub force: na::Vector3<f64>,
    /// Unit vector from the foot centre to the knee, world frame: the axis of the
    /// single-axis foot force sensor.
    pub shin_axis: na::Vector3<f64>,
    /// Velocity of the foot's contact point (centre − r·n), world frame, m/s: zero
    /// while rolling without slip.
    pub contact_velocity: na::Vector3<f64>,
}

const ROBOT_GROUP: Group = Group::GROUP_1;
const WORLD_GROUP: Group = Group::GROUP_2;
/// Largest gap between a foot and the world that still counts as touching, m.
const TOUCHING: f32 = 5e-4;

fn v(x: f64, y: f64, z: f64) -> Vector {
    Vector::new(x as f32, y as f32, z as f32)
}

fn to_na(p: Vector) -> na::Vector3<f64> {
    na::Vector3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z))
}

fn box_inertia(mass: f64, size: [f64; 3]) -> Vector {
    let [x, y, z] = size;
    v(
        mass * (y * y + z * z) / 12.0,
        mass * (x * x + z * z) / 12.0,
        mass * (x * x + y * y) / 12.0,
    )
}

struct JointLink {
    /// The child body of the joint.
    body: RigidBodyHandle,
    /// The parent body.
    parent: RigidBodyHandle,
    /// Link id in the multibody.
    link_id: usize,
    /// Joint axis in the child's frame.
    axis: Vector,
}

/// The simulated world: the robot multibody, the ground and the boxes.
pub struct Physics {
    world: PhysicsWorld,
    model: RobotModel,
    body: RigidBodyHandle,
    joints: Vec<JointLink>,
    lower_legs: [RigidBodyHandle; 4],
    feet: [ColliderHandle; 4],
    multibody: MultibodyIndex,
    steps: u64,
}

impl Physics {
    /// Builds the world with the robot standing on its feet at `start`.
    pub fn new(model: &RobotModel, terrain: &Terrain, start: &StartPose) -> Physics {
        let mut world = PhysicsWorld::new();
        world.gravity = v(0.0, 0.0, -GRAVITY);
        let params = &mut world.integration_parameters;
        params.dt = DT as f32;
        params.num_solver_iterations = 1;
        params.contact_recycling = false;

        let world_groups =
            InteractionGroups::new(WORLD_GROUP, ROBOT_GROUP, InteractionTestMode::And);
        let robot_groups =
            InteractionGroups::new(ROBOT_GROUP, WORLD_GROUP, InteractionTestMode::And);

        // Ground: a thick slab whose top is z = 0.
        let ground = world.insert_body(RigidBodyBuilder::fixed());
        world.insert_collider(
            ColliderBuilder::cuboid(100.0, 100.0, 0.5)
                .translation(v(0.0, 0.0, -0.5))
                .friction(terrain.friction as f32)
                .collision_groups(world_groups),
            Some(ground),
        );
        for b in &terrain.boxes {
            let pose = Pose::from_parts(
                v(b.center[0], b.center[1], b.center[2]),
                Rotation::from_rotation_z(b.yaw as f32),
            );
            let handle = world.insert_body(RigidBodyBuilder::fixed().pose(pose));
            world.insert_collider(
                ColliderBuilder::cuboid(
                    (b.size[0] / 2.0) as f32,
                    (b.size[1] / 2.0) as f32,
                    (b.size[2] / 2.0) as f32,
                )
                .friction(terrain.friction as f32)
                .collision_groups(world_groups),
                Some(handle),
            );
        }

        // The body, at the origin of its frame; posed after the legs are attached.
        let body = world.insert_body(
            RigidBodyBuilder::dynamic()
                .additional_mass_properties(MassProperties::new(
                    Vector::ZERO,
                    model.body_mass as f32,
                    v(
                        model.body_inertia[0],
                        model.body_inertia[1],
                        model.body_inertia[2],
                    ),
                ))
                .can_sleep(false),
        );
        let h = model.body_half_extents;
        world.insert_collider(
            ColliderBuilder::cuboid(h[0] as f32, h[1] as f32, h[2] as f32)
                .density(0.0)
                .friction(terrain.friction as f32)
                .collision_groups(robot_groups),
            Some(body),
        );

        let radius = model.geometry.foot_radius;
        let mut joints = Vec::with_capacity(12);
        let mut lower_legs = [body; 4];
        let mut feet = Vec::with_capacity(4);
        for leg in Leg::ALL {
            let g = model.geometry.leg(leg);
            let side = g.hip_pitch_offset_y;
            let link = |world: &mut PhysicsWorld, mass: f64, com: [f64; 3], size: [f64; 3]| {
                world.insert_body(
                    RigidBodyBuilder::dynamic()
                        .additional_mass_properties(MassProperties::new(
                            v(com[0], com[1], com[2]),
                            mass as f32,
                            box_inertia(mass, size),
                        ))
                        .can_sleep(false),
                )
            };
            let hip = link(
                &mut world,
                model.hip_mass,
                [0.0, side / 2.0, 0.0],
                [0.03, 0.024, 0.03],
            );
            let upper = link(
                &mut world,
                model.upper_leg_mass,
                [0.0, 0.0, -g.upper_leg_length / 2.0],
                [0.02, 0.015, g.upper_leg_length],
            );
            let f = g.foot_center;
            let lower = link(
                &mut world,
                model.lower_leg_mass,
                [f[0] / 2.0, f[1] / 2.0, f[2] / 2.0],
                [0.015, 0.012, (f[0] * f[0] + f[2] * f[2]).sqrt()],
            );
            let foot = world.insert_collider(
                ColliderBuilder::ball(radius as f32)
                    .translation(v(f[0], f[1], f[2]))
                    .density(0.0)
                    .friction(terrain.friction as f32)
                    .collision_groups(robot_groups),
                Some(lower),
            );
            feet.push(foot);
            lower_legs[leg.index()] = lower;
            let o = g.hip_roll_origin;
            let chain = [
                (body, hip, Vector::X, v(o[0], o[1], o[2]), g.limits[0]),
                (hip, upper, Vector::Y, v(0.0, side, 0.0), g.limits[1]),
                (
                    upper,
                    lower,
                    Vector::Y,
                    v(0.0, 0.0, -g.upper_leg_length),
                    g.limits[2],
                ),
            ];
            for (parent, child, axis, anchor, limits) in chain {
                let joint = RevoluteJointBuilder::new(axis)
                    .local_anchor1(anchor)
                    .local_anchor2(Vector::ZERO)
                    .limits([limits.lower as f32, limits.upper as f32]);
                world
                    .multibody_joints
                    .insert(parent, child, joint, true)
                    .expect("a tree of revolute joints is a valid multibody");
                let link_id = world
                    .multibody_joints
                    .rigid_body_link(child)
                    .expect("the child was just linked")
                    .id;
                joints.push(JointLink {
                    body: child,
                    parent,
                    link_id,
                    axis,
                });
            }
        }
        let multibody = world
            .multibody_joints
            .rigid_body_link(body)
            .expect("the body is the multibody's root")
            .multibody;
        let feet: [ColliderHandle; 4] = feet.try_into().expect("four feet");

        let mut physics = Physics {
            world,
            model: model.clone(),
            body,
            joints,
            lower_legs,
            feet,
            multibody,
            steps: 0,
        };
        physics.place(start);
        physics
    }

    /// Puts the body at `start` with its lowest foot just touching z = 0.
    fn place(&mut self, start: &StartPose) {
        let lowest = Leg::ALL
            .iter()
            .map(|&leg| {
                let q = &start.joint_angles[leg.index() * 3..leg.index() * 3 + 3];
                self.model
                    .geometry
                    .leg(leg)
                    .foot_position([q[0], q[1], q[2]])
                    .z
            })
            .fold(f64::INFINITY, f64::min);
        let height = -lowest + self.model.geometry.foot_radius;
        let pose = Pose::from_parts(
            v(start.xy[0], start.xy[1], height),
            Rotation::from_rotation_z(start.yaw as f32),
        );
        if let Some(rb) = self.world.bodies.get_mut(self.body) {
            rb.set_position(pose, true);
        }
        let mb = self
            .world
            .multibody_joints
            .get_multibody_mut(self.multibody)
            .expect("the robot's multibody exists");
        let mut displacement = vec![0.0f32; mb.ndofs()];
        let mut dofs = Vec::with_capacity(12);
        for (joint, angle) in self.joints.iter().zip(start.joint_angles) {
            if let Some(link) = mb.link(joint.link_id) {
                displacement[link.assembly_id()] = angle as f32;
                dofs.push(link.assembly_id());
            }
        }
        for dof in dofs {
            mb.armature_mut()[dof] = self.model.armature as f32;
        }
        mb.apply_displacements(&displacement);
        mb.forward_kinematics(&self.world.bodies, true);
        mb.update_rigid_bodies(&mut self.world.bodies, true);
    }

    fn multibody(&self) -> &Multibody {
        self.world
            .multibody_joints
            .get_multibody(self.multibody)
            .expect("the robot's multibody exists")
    }

    /// Joint angles, rad, wire order.
    pub fn joint_angles(&self) -> [f64; 12] {
        let mb = self.multibody();
        std::array::from_fn(|i| {
            mb.link(self.joints[i].link_id)
                .map_or(0.0, |l| f64::from(l.joint.coords()[3]))
        })
    }

    /// Joint velocities, rad/s, wire order.
    pub fn joint_velocities(&self) -> [f64; 12] {
        let mb = self.multibody();
        std::array::from_fn(|i| {
            mb.link(self.joints[i].link_id)
                .map_or(0.0, |l| f64::from(mb.joint_velocity(l)[0]))
        })
    }

    /// Advances the world by [`DT`] with these joint torques (N·m, wire order) held
    /// over the step.
    pub fn step(&mut self, torques: &[f64; 12]) {
        for joint in &self.joints {
            for handle in [joint.body, joint.parent] {
                if let Some(rb) = self.world.bodies.get_mut(handle) {
                    rb.reset_torques(false);
                }
            }
        }
        for (joint, &tau) in self.joints.iter().zip(torques) {
            let Some(child) = self.world.bodies.get(joint.body) else {
                continue;
            };
            let axis = child.rotation() * joint.axis * tau as f32;
            if let Some(rb) = self.world.bodies.get_mut(joint.body) {
                rb.add_torque(axis, true);
            }
            if let Some(rb) = self.world.bodies.get_mut(joint.parent) {
                rb.add_torque(-axis, true);
            }
        }
        self.world.step();
        self.steps += 1;
    }

    /// Simulated time since the start, s.
    pub fn time(&self) -> f64 {
        self.steps as f64 * DT
    }

    /// Steps taken since the start.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The body's true pose in the world.
    pub fn body_pose(&self) -> na::Isometry3<f64> {
        let p = self.world.bodies[self.body].position();
        let q = p.rotation;
        na::Isometry3::from_parts(
            na::Translation3::from(to_na(p.translation)),
            na::UnitQuaternion::new_normalize(na::Quaternion::new(
                f64::from(q.w),
                f64::from(q.x),
                f64::from(q.y),
                f64::from(q.z),
            )),
        )
    }

    /// The body's true linear velocity (world frame, m/s) and angular velocity
    /// (world frame, rad/s).
    pub fn body_velocity(&self) -> (na::Vector3<f64>, na::Vector3<f64>) {
        let rb = &self.world.bodies[self.body];
        (to_na(rb.linvel()), to_na(rb.angvel()))
    }

    /// The true state of each foot, in [`Leg`] order.
    pub fn feet(&self) -> [FootTruth; 4] {
        let radius = self.model.geometry.foot_radius;
        std::array::from_fn(|i| {
            let lower = &self.world.bodies[self.lower_legs[i]];
            let f = self.model.geometry.legs[i].foot_center;
            // From the link's pose: collider poses are only refreshed inside a step.
            let center = to_na(lower.position() * v(f[0], f[1], f[2]));
            let mut force = na::Vector3::zeros();
            let mut normal = na::Vector3::z();
            let mut in_contact = false;
            for pair in self.world.narrow_phase.contact_pairs_with(self.feet[i]) {
                // Rapier keeps contacts within its prediction distance (a foot
                // centimetres above the floor): touching means no gap.
                let touching = pair
                    .manifolds()
                    .iter()
                    .any(|m| m.points.iter().any(|p| p.dist <= TOUCHING));
                if !touching {
                    continue;
                }
                in_contact = true;
                // The pair's impulse pushes collider1 away from collider2.
                let sign = if pair.collider1 == self.feet[i] {
                    -1.0
                } else {
                    1.0
                };
                let impulse = to_na(pair.total_impulse()) * sign;
                force += impulse / DT;
                if impulse.norm() > 0.0 {
                    normal = impulse.normalize();
                }
            }
            let contact = center - normal * radius;
            let lever = contact - to_na(lower.center_of_mass());
            let contact_velocity = to_na(lower.linvel()) + to_na(lower.angvel()).cross(&lever);
            let knee = to_na(lower.translation());
            FootTruth {
                center,
                shin_axis: (knee - center).normalize(),
                in_contact,
                force,
                contact_velocity,
            }
        })
    }

    /// Distance along a ray (world frame) to the nearest ground or box within
    /// `max_range`, m; the robot itself is not seen.
    pub fn ray_distance(
        &self,
        origin: na::Vector3<f64>,
        direction: na::Vector3<f64>,
        max_range: f64,
    ) -> Option<f64> {
        let ray = Ray::new(
            v(origin.x, origin.y, origin.z),
            v(direction.x, direction.y, direction.z).normalize(),
        );
        let filter = QueryFilter::new().groups(InteractionGroups::new(
            ROBOT_GROUP,
            WORLD_GROUP,
            InteractionTestMode::And,
        ));
        self.world
            .cast_ray(&ray, max_range as f32, true, filter)
            .map(|(_, distance)| f64::from(distance))
    }

    /// The robot model this world was built with.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat() -> Terrain {
        Terrain {
            friction: 0.8,
            boxes: Vec::new(),
        }
    }

    fn standing() -> StartPose {
        StartPose {
            xy: [0.0, 0.0],
            yaw: 0.0,
            joint_angles: STAND_ANGLES,
        }
    }

    #[test]
    fn joint_readings_and_feet_match_the_cores_kinematics() {
        let model = RobotModel::default();
        let mut start = standing();
        start.joint_angles[0] = 0.1;
        start.joint_angles[4] = 0.5;
        start.joint_angles[8] = 1.1;
        let physics = Physics::new(&model, &flat(), &start);
        let q = physics.joint_angles();
        for (a, b) in q.iter().zip(start.joint_angles) {
            assert!((a - b).abs() < 1e-5, "{q:?}");
        }
        let body = physics.body_pose();
        for (leg, foot) in Leg::ALL.into_iter().zip(physics.feet()) {
            let j = &q[leg.index() * 3..leg.index() * 3 + 3];
            let expected =
                body * na::Point3::from(model.geometry.leg(leg).foot_position([j[0], j[1], j[2]]));
            assert!(
                (foot.center - expected.coords).norm() < 1e-5,
                "{leg:?}: {:?} vs {expected:?}",
                foot.center
            );
        }
    }
}
