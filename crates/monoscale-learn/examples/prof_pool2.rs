use burn::tensor::{Device, Distribution, Tensor};
fn main() {
    let device = Device::flex();
    let x = Tensor::<4>::random([1, 64, 96, 320], Distribution::Uniform(-1.0, 1.0), &device);
    let spec = monoscale_learn::pool::PoolSpec {
        kernel: [3, 3],
        stride: [2, 2],
        padding: [1, 1],
    };
    for _ in 0..300 {
        monoscale_learn::pool::max_pool2d(x.clone(), spec).dims();
    }
}
