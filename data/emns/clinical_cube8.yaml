# A clinical-scale electromagnetic navigation system built for steer's tests and studies:
# 8 coils at the corners of a cube of half-side 0.35 m, each one point dipole (an order-one
# exterior MPEM source) pointing at the centre; 1 A gives 1 mT at the centre along each
# coil's axis (B_1 = 1e-3 r^3 / 2, r = 0.606 m). Written by make_clinical_cube8.py.
# Licence: the project's (MIT OR Apache-2.0).
System_Name: Clinical_Cube8_Point_Dipoles
Workspace_Dimensions: [[-0.15, 0.15], [-0.15, 0.15], [-0.15, 0.15]]
Coil_List: [Coil_0, Coil_1, Coil_2, Coil_3, Coil_4, Coil_5, Coil_6, Coil_7]
Coil_0:
  Source_List: [Src_0]
  Src_0:
    A_Coeff: ~
    B_Coeff: [0.00011139251756177338]
    Source_Position: [-0.35, -0.35, -0.35]
    Source_Direction: [0.5773502691896258, 0.5773502691896258, 0.5773502691896258]
Coil_1:
  Source_List: [Src_0]
  Src_0:
    A_Coeff: ~
    B_Coeff: [0.00011139251756177338]
    Source_Position: [-0.35, -0.35, 0.35]
    Source_Direction: [0.5773502691896258, 0.5773502691896258, -0.5773502691896258]
Coil_2:
  Source_List: [Src_0]
  Src_0:
    A_Coeff: ~
    B_Coeff: [0.00011139251756177338]
    Source_Position: [-0.35, 0.35, -0.35]
    Source_Direction: [0.5773502691896258, -0.5773502691896258, 0.5773502691896258]
Coil_3:
  Source_List: [Src_0]
  Src_0:
    A_Coeff: ~
    B_Coeff: [0.00011139251756177338]
    Source_Position: [-0.35, 0.35, 0.35]
    Source_Direction: [0.5773502691896258, -0.5773502691896258, -0.5773502691896258]
Coil_4:
  Source_List: [Src_0]
  Src_0:
    A_Coeff: ~
    B_Coeff: [0.00011139251756177338]
    Source_Position: [0.35, -0.35, -0.35]
    Source_Direction: [-0.5773502691896258, 0.5773502691896258, 0.5773502691896258]
Coil_5:
  Source_List: [Src_0]
  Src_0:
    A_Coeff: ~
    B_Coeff: [0.00011139251756177338]
    Source_Position: [0.35, -0.35, 0.35]
    Source_Direction: [-0.5773502691896258, 0.5773502691896258, -0.5773502691896258]
Coil_6:
  Source_List: [Src_0]
  Src_0:
    A_Coeff: ~
    B_Coeff: [0.00011139251756177338]
    Source_Position: [0.35, 0.35, -0.35]
    Source_Direction: [-0.5773502691896258, -0.5773502691896258, 0.5773502691896258]
Coil_7:
  Source_List: [Src_0]
  Src_0:
    A_Coeff: ~
    B_Coeff: [0.00011139251756177338]
    Source_Position: [0.35, 0.35, 0.35]
    Source_Direction: [-0.5773502691896258, -0.5773502691896258, -0.5773502691896258]
