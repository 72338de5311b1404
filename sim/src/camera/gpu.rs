//! Off-screen depth rendering with wgpu (placeholder until the renderer lands).

use super::View;
use crate::geometry::World;

pub struct GpuDepth {
    adapter: String,
}

impl GpuDepth {
    pub fn new(_width: u32, _height: u32) -> Result<Self, String> {
        Err("no GPU renderer in this build".into())
    }

    pub fn with_adapters(
        width: u32,
        height: u32,
        _adapters: super::Adapters,
    ) -> Result<Self, String> {
        Self::new(width, height)
    }

    pub fn adapter(&self) -> &str {
        &self.adapter
    }

    pub fn render(&mut self, world: &World, view: &View, out: &mut Vec<f32>) {
        super::cast_depth(world, view, out);
    }
}
